"""Contact-force estimation (the paper's Appendix A).

The object's equations of motion (12) give the environment wrench on the object

.. math::
    \\hat F_c = M \\ddot{\\hat x} + F_\\omega - F_o - G F_e  \\qquad (A.5)

from the measured wrist wrenches (G F_e) and an estimate of the object acceleration, which is not measured:

- :class:`DesiredAccelerationEstimator`: the desired acceleration x_dd_des (used by OIC);
- :class:`CommandedAccelerationEstimator`: the last commanded acceleration (A.2)
  x_dd_cmd = M_des^-1 (M_des x_dd_des + k_d e_dot + k_p e + F_c_hat) (used by OIC);
- :class:`VelocityDifferenceEstimator`: the backward difference of the measured velocity (A.3);
- :class:`PoseDifferenceEstimator`: the second difference of the measured pose (A.4) (orientation increments by
  ``log3`` in angular coordinates, wrapped Euler-angle differences in Euler coordinates);
- :class:`ContactForceOracle`: the true contact force from a callable (evaluation only, e.g. to check the error
  analysis (26) with the exact F_c; it is not part of the measurements).

Every estimator works in the coordinates and task rows of the :class:`~mic_pin.core.payload.ObjectModel` it is given
and returns F_c_hat there (angular coordinates: the wrench (f, n) at the CoM, world-aligned [N, N m]). Each is
stateful (histories, last command): call :meth:`ContactForceEstimator.reset` between runs. An optional first-order
low-pass filter (time constant ``filter_time_constant`` [s]) smooths the estimate.

Default filtering (:data:`DEFAULT_FILTER_TIME_CONSTANT`): the estimator a controller builds when none is named
(``make_estimator(None)``: MIC's (A.3), OIC's (A.2)) low-passes its estimate with a time constant of 50 ms. Against
a stiff environment the raw estimate carries the contact's fast modes (hundreds of Hz for walls of 1e6-1e8 N/m)
back into the command one control period late, and the loop chatters; a low-pass whose corner (1/tau = 20 rad/s)
lies above the impedance's natural frequency (sqrt(k_p / M_des), 8.9 rad/s for the default gains) and far below the
contact's modes keeps the impedance's response and removes the chatter (``mic-pin stiffness`` maps the boundary;
docs/stiff_contact.md has the figures). An estimator named explicitly (``"velocity_difference"``, ...) is
unfiltered unless ``filter_time_constant`` is given, as the paper's examples use them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Measurement
from mic_pin.core.payload import ObjectModel
from mic_pin.core.wrenches import wrench_sum_at
from mic_pin.exceptions import InvalidInputError, NonFiniteError

__all__ = [
    "DEFAULT_FILTER_TIME_CONSTANT",
    "CommandedAccelerationEstimator",
    "ContactForceEstimator",
    "ContactForceOracle",
    "DesiredAccelerationEstimator",
    "PoseDifferenceEstimator",
    "VelocityDifferenceEstimator",
    "ee_wrench_on_object",
    "make_estimator",
]


#: Low-pass time constant [s] of the estimator a controller builds by default (``make_estimator(None)``).
DEFAULT_FILTER_TIME_CONSTANT = 0.05


def ee_wrench_on_object(
    wrenches: Sequence[np.ndarray] | np.ndarray, points: Sequence[np.ndarray] | np.ndarray, com: np.ndarray
) -> np.ndarray:
    """Total wrench the end-effectors apply on the object, world-aligned at its CoM (G F_e in angular coordinates).

    Args:
        wrenches: Per EE, the wrench (f, n) [N, N m] it applies on the object at its EE origin, world-aligned
            ((n, 6) array or a list).
        points: Per EE, its EE origin in the world [m] ((n, 3) array or a list).
        com: Object CoM in the world [m].

    Returns:
        The (6,) wrench at the CoM [N, N m] (:func:`mic_pin.core.wrenches.wrench_sum_at`).
    """
    return wrench_sum_at(wrenches, points, com)


class ContactForceEstimator:
    """Base: F_c_hat by (A.5) from an acceleration estimate supplied by :meth:`acceleration`.

    A compiled controller tick (:mod:`controllers.mic_kernel`) may evaluate (A.5) itself from
    :meth:`estimate_acceleration` when the estimator declares it (:attr:`a5_estimate`, see :meth:`kernel_support`).

    Args:
        filter_time_constant: First-order low-pass time constant on the estimate [s]; 0 (default) disables it.
    """

    name = "base"
    #: Declared capability: :meth:`estimate` is (A.5) of :meth:`estimate_acceleration` (then filtered), as the
    #: base class's. A subclass that overrides :meth:`estimate` without declaring this gets False.
    a5_estimate: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "estimate" in cls.__dict__ and "a5_estimate" not in cls.__dict__:
            cls.a5_estimate = False  # a new estimate that says nothing of (A.5): not for a compiled tick

    def __init__(self, filter_time_constant: float = 0.0) -> None:
        tc = float(filter_time_constant)
        if not np.isfinite(tc) or tc < 0.0:
            raise InvalidInputError(
                f"filter_time_constant must be >= 0, got {filter_time_constant!r}",
                name="filter_time_constant",
                value=filter_time_constant,
            )
        self.filter_time_constant = tc
        self._filtered: np.ndarray | None = None
        self._t_filter: float | None = None
        self.last_acceleration: np.ndarray | None = None

    def reset(self) -> None:
        """Forget every history (call between runs)."""
        self._filtered = None
        self._t_filter = None
        self.last_acceleration = None

    def snapshot(self) -> dict[str, Any]:
        """The estimator's state, for :meth:`restore` (a controller takes one before a tick, restores it on failure).

        A shallow copy of the instance attributes: an estimator replaces its state attributes (new arrays, tuples,
        lists) rather than mutating them in place, as every estimator here does; one that mutates overrides both.
        """
        return self.__dict__.copy()

    def restore(self, state: dict[str, Any]) -> None:
        """Return to a :meth:`snapshot` (a rejected tick then leaves no trace)."""
        self.__dict__.clear()
        self.__dict__.update(state)

    def acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """The object acceleration estimate in ``obj``'s coordinates (task rows)."""
        raise NotImplementedError

    def estimate_acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """This tick's acceleration estimate (:meth:`acceleration`), kept as :attr:`last_acceleration`.

        The first half of :meth:`estimate`; a compiled controller tick calls it and evaluates (A.5) itself.
        """
        xdd = self.acceleration(t, obj, xdd_des)
        self.last_acceleration = xdd
        return xdd

    def kernel_support(self) -> str | None:
        """None when a compiled controller may take over :meth:`estimate`, else the reason it may not.

        It may when the estimate is (A.5) of :meth:`estimate_acceleration` (:attr:`a5_estimate`), filtered or not
        (the compiled tick applies the low-pass step of :meth:`filter_gain` and records it by :meth:`record_filtered`).
        """
        if not self.a5_estimate:
            return f"estimator {type(self).__name__} (only (A.5) estimators are compiled)"
        return None

    @property
    def filtered(self) -> np.ndarray | None:
        """The last filtered estimate (None: no filter, or no tick since :meth:`reset`)."""
        return self._filtered

    def filter_gain(self, t: float) -> float | None:
        """The low-pass step at time t: F = F_prev + a (F_raw - F_prev) with a = dt / (tau + dt), returned as a.

        None when the raw estimate passes unchanged: no filter, or the first tick since :meth:`reset` (which starts
        the filter at the raw value).
        """
        if self.filter_time_constant <= 0.0 or self._filtered is None or self._t_filter is None:
            return None
        dt = max(t - self._t_filter, 0.0)
        return dt / (self.filter_time_constant + dt)

    def record_filtered(self, t: float, value: np.ndarray) -> None:
        """Keep ``value`` (this tick's filtered estimate, the estimator's own array) as the filter's state at t."""
        self._filtered, self._t_filter = value, t

    def observe_command(self, xdd_cmd: np.ndarray) -> None:
        """Told by the controller, after each tick, the commanded object acceleration (A.2) it used."""

    def estimate(
        self,
        t: float,
        obj: ObjectModel,
        ee_wrench: np.ndarray,
        xdd_des: np.ndarray,
        measurement: Measurement | None = None,
    ) -> np.ndarray:
        """F_c_hat (A.5) at time t.

        Args:
            t: Time [s].
            obj: The controller's object model, already updated at the measured state.
            ee_wrench: Total wrench the EEs apply on the object (f, n) at the CoM, world-aligned
                (:func:`ee_wrench_on_object` of the measured wrist wrenches).
            xdd_des: Desired object acceleration in ``obj``'s coordinates (task rows).
            measurement: The raw measurement (used only by the oracle).

        Returns:
            The contact wrench estimate in ``obj``'s coordinates, task rows.
        """
        xdd = self.estimate_acceleration(t, obj, xdd_des)
        raw = obj.contact_force(xdd, ee_wrench)
        return self._filter(t, raw)

    def _filter(self, t: float, raw: np.ndarray) -> np.ndarray:
        if self.filter_time_constant <= 0.0:
            return raw
        a = self.filter_gain(t)
        if a is None or self._filtered is None:
            self.record_filtered(t, raw.copy())
            return raw
        self.record_filtered(t, self._filtered + a * (raw - self._filtered))
        return self._filtered.copy()


class DesiredAccelerationEstimator(ContactForceEstimator):
    """x_dd_hat = x_dd_des (Schneider and Cannon's first choice; unreliable after contact)."""

    name = "desired"

    def acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """The desired acceleration itself."""
        return np.asarray(xdd_des, dtype=float)


class CommandedAccelerationEstimator(ContactForceEstimator):
    """x_dd_hat = the last commanded acceleration (A.2) (the desired one before the first command)."""

    name = "commanded"

    def __init__(self, filter_time_constant: float = 0.0) -> None:
        super().__init__(filter_time_constant)
        self._last_cmd: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last command."""
        super().reset()
        self._last_cmd = None

    def observe_command(self, xdd_cmd: np.ndarray) -> None:
        """Store the command for the next tick."""
        self._last_cmd = np.array(xdd_cmd, dtype=float)

    def acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """The last command (or x_dd_des on the first tick)."""
        return self._last_cmd if self._last_cmd is not None else np.asarray(xdd_des, dtype=float)


class VelocityDifferenceEstimator(ContactForceEstimator):
    """(A.3): x_dd_hat = (x_dot(t) - x_dot(t - dt)) / dt from successive measured velocities.

    dt is the time between successive calls (the control period). Before two samples exist the acceleration is
    taken as zero; a repeated time stamp keeps the previous estimate.
    """

    name = "velocity_difference"

    def __init__(self, filter_time_constant: float = 0.0) -> None:
        super().__init__(filter_time_constant)
        self._prev: tuple[float, np.ndarray] | None = None
        self._acc: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the velocity history."""
        super().reset()
        self._prev = None
        self._acc = None

    def acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """Backward difference of ``obj.xdot``."""
        xd = obj.xdot.copy()
        if self._prev is None:
            self._prev = (t, xd)
            self._acc = np.zeros_like(xd)
            return self._acc
        t0, xd0 = self._prev
        dt = t - t0
        if dt > 0.0:
            self._acc = (xd - xd0) / dt
            self._prev = (t, xd)
        assert self._acc is not None
        return self._acc


class PoseDifferenceEstimator(ContactForceEstimator):
    """(A.4): the second difference of the measured pose, x_dd_hat = (x_t - 2 x_{t-dt} + x_{t-2dt}) / dt^2.

    Non-uniform steps use the three-point formula 2 (d1/h1 - d0/h0) / (h0 + h1). Orientation increments are
    ``log3(R_k R_{k-1}^T)`` (angular coordinates) or wrapped roll-pitch-yaw differences (Euler coordinates).
    Zero until three samples exist.
    """

    name = "pose_difference"

    def __init__(self, filter_time_constant: float = 0.0) -> None:
        super().__init__(filter_time_constant)
        self._hist: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._acc: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the pose history."""
        super().reset()
        self._hist = []
        self._acc = None

    @staticmethod
    def _increment(
        obj: ObjectModel, a: tuple[float, np.ndarray, np.ndarray], b: tuple[float, np.ndarray, np.ndarray]
    ) -> np.ndarray:
        d = np.empty(6)
        d[:3] = b[1] - a[1]
        if obj.coordinates == "euler":
            d[3:] = np.mod(pin.rpy.matrixToRpy(b[2]) - pin.rpy.matrixToRpy(a[2]) + np.pi, 2 * np.pi) - np.pi
        else:
            d[3:] = pin.log3(b[2] @ a[2].T)
        return d[obj.rows]

    def acceleration(self, t: float, obj: ObjectModel, xdd_des: np.ndarray) -> np.ndarray:
        """Second difference of the last three poses."""
        if self._hist and t <= self._hist[-1][0]:
            return self._acc if self._acc is not None else np.zeros(obj.dim)
        self._hist = [*self._hist[-2:], (t, obj.position.copy(), obj.rotation.copy())]  # replaced, not mutated
        if len(self._hist) < 3:
            self._acc = np.zeros(obj.dim)
            return self._acc
        s0, s1, s2 = self._hist
        h0, h1 = s1[0] - s0[0], s2[0] - s1[0]
        d0 = self._increment(obj, s0, s1)
        d1 = self._increment(obj, s1, s2)
        self._acc = 2.0 * (d1 / h1 - d0 / h0) / (h0 + h1)
        return self._acc


class ContactForceOracle(ContactForceEstimator):
    """The true contact force from a callable: for evaluation (e.g. the error analysis (26)), not measurement.

    Args:
        contact_force: ``f(measurement) -> (6,)`` the true environment wrench (f, n) [N, N m] on the object,
            world-aligned at its CoM. It is converted to the object model's coordinates and task rows.
    """

    name = "oracle"
    a5_estimate = False  # the true contact force, not (A.5)

    def __init__(self, contact_force: Callable[[Measurement], Any]) -> None:
        super().__init__(0.0)
        if not callable(contact_force):
            raise InvalidInputError(
                "contact_force must be callable: f(measurement) -> (6,) wrench",
                name="contact_force",
                value=contact_force,
            )
        self.contact_force = contact_force

    def estimate(
        self,
        t: float,
        obj: ObjectModel,
        ee_wrench: np.ndarray,
        xdd_des: np.ndarray,
        measurement: Measurement | None = None,
    ) -> np.ndarray:
        """The oracle's wrench in the model's coordinates."""
        if measurement is None:
            raise InvalidInputError("ContactForceOracle needs the measurement", name="measurement")
        w = np.asarray(self.contact_force(measurement), dtype=float).reshape(-1)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise NonFiniteError("contact_force oracle output (must be a finite (6,) wrench)", w)
        return obj.to_generalized(w)


_ESTIMATORS: dict[str, type[ContactForceEstimator]] = {
    "desired": DesiredAccelerationEstimator,
    "commanded": CommandedAccelerationEstimator,
    "velocity_difference": VelocityDifferenceEstimator,
    "pose_difference": PoseDifferenceEstimator,
}


def make_estimator(
    spec: str | ContactForceEstimator | None,
    default: str = "velocity_difference",
    filter_time_constant: float | None = None,
) -> ContactForceEstimator:
    """An estimator from a name (``desired``, ``commanded``, ``velocity_difference``, ``pose_difference``) or as is.

    Args:
        spec: A name, an instance (returned as is) or None (the ``default`` name).
        default: The name used for ``spec=None``.
        filter_time_constant: Its low-pass time constant [s]; None: :data:`DEFAULT_FILTER_TIME_CONSTANT` for
            ``spec=None`` (the library's default estimator is filtered) and 0 (unfiltered) for a name.

    Raises:
        InvalidInputError: unknown name.
    """
    if isinstance(spec, ContactForceEstimator):
        return spec
    name = default if spec is None else spec
    if name not in _ESTIMATORS:
        raise InvalidInputError(
            f"unknown estimator {name!r}; valid: {', '.join(sorted(_ESTIMATORS))} or an estimator instance",
            name="estimator",
            value=name,
        )
    if filter_time_constant is None:
        filter_time_constant = DEFAULT_FILTER_TIME_CONSTANT if spec is None else 0.0
    return _ESTIMATORS[name](filter_time_constant)
