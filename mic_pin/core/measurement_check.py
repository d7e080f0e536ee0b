"""The measurement contract, checked once per tick and shared by every controller and both MIC paths.

:class:`MeasurementChecker` turns a :class:`~mic_pin.core.control.Measurement` into a
:class:`CheckedMeasurement` (float64 arrays of the exact shapes, C-contiguous, finite; the object pose checked) or
raises a :mod:`mic_pin.exceptions` error that names the field and the arm, e.g. ``wrist_wrenches[1] must have shape
(6,), got (5,)``. It changes nothing: a controller checks first, computes, and only then commits the time stamp
(:meth:`MeasurementChecker.accept`), so a rejected tick leaves it as it was.

The rules:

- ``q[i]``, ``v[i]``: real arrays of shape (nq_i,), (nv_i,); ``object_twist``, ``wrist_wrenches[i]``: shape (6,).
  One entry per arm. Lists, tuples and arrays of any memory layout or stride are accepted alike (converted to
  contiguous float64); complex, string, object (ragged, None) or boolean data are rejected
  (:class:`~mic_pin.exceptions.InvalidInputError`), and so are other shapes (:class:`~mic_pin.exceptions.ShapeError`:
  no reshaping, a (6, 1) wrench is not a (6,) one).
- Every entry finite (:class:`~mic_pin.exceptions.NonFiniteError`).
- ``object_pose`` a ``pinocchio.SE3`` whose rotation is orthonormal with determinant +1 within
  :data:`ROTATION_TOLERANCE` (rows a, b, c: |a|^2 - 1, |b|^2 - 1, a.b and every component of c - a x b at most that
  in magnitude).
- The clock: ``t`` a real scalar, finite, ``|t| <= MAX_ABS_TIME``; after the first accepted tick, strictly after the
  last accepted time and at most ``max_time_step`` after it. A repeated, backward or too-far-ahead stamp raises
  :class:`~mic_pin.exceptions.TimeStampError`, which carries the last accepted time. ``reset()`` forgets it.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError, TimeStampError
from mic_pin.validation import as_real

__all__ = [
    "MAX_ABS_TIME",
    "ROTATION_TOLERANCE",
    "CheckedMeasurement",
    "MeasurementChecker",
    "as_real_array",
    "check_pose",
    "largest_input",
]

#: Largest accepted deviation of the object rotation from a proper rotation (see the module doc).
ROTATION_TOLERANCE = 1e-6
#: Largest accepted |t| [s].
MAX_ABS_TIME = 1e9

_F8 = np.dtype(np.float64)
_S6 = (6,)
_new = tuple.__new__  # _new(CheckedMeasurement, fields): the NamedTuple without its Python-level __new__


class CheckedMeasurement(NamedTuple):
    """A measurement that passed :meth:`MeasurementChecker.check`.

    Attributes:
        t: Time [s] as a float.
        q: Per arm, joint positions [rad], float64 (nq_i,) (the given list when it already was so).
        v: Per arm, joint velocities [rad/s], float64 (nv_i,).
        object_pose: The object CoM frame (the given ``pinocchio.SE3``).
        H: Its homogeneous matrix (4, 4) (a fresh array).
        object_twist: (v_G, omega) [m/s, rad/s], float64 C-contiguous (6,).
        wrist_wrenches: Per arm, (f, n) [N, N m], float64 C-contiguous (6,).
        finite: Whether the values were checked finite (False when the caller deferred it, see
            :meth:`MeasurementChecker.check`).
    """

    t: float
    q: Sequence[np.ndarray]
    v: Sequence[np.ndarray]
    object_pose: pin.SE3
    H: np.ndarray
    object_twist: np.ndarray
    wrist_wrenches: Sequence[np.ndarray]
    finite: bool


def as_real_array(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a C-contiguous float64 array of exactly ``shape`` (no finiteness check).

    Raises:
        InvalidInputError: not real numbers (complex, strings, None, ragged nesting, booleans).
        ShapeError: another shape.
    """
    arr = as_real(value, name)
    if arr.shape != shape:
        raise ShapeError(name, shape, tuple(arr.shape))
    return np.ascontiguousarray(arr, dtype=_F8)


def check_pose(pose: Any, name: str) -> pin.SE3:
    """``pose`` if it is a ``pinocchio.SE3`` with finite entries and a proper rotation (:data:`ROTATION_TOLERANCE`).

    Raises:
        InvalidInputError: not an SE3, or its rotation not orthonormal with det +1.
        NonFiniteError: NaN or inf entries.
    """
    if not isinstance(pose, pin.SE3):
        raise InvalidInputError(f"{name}: expected a pinocchio.SE3, got {type(pose).__name__}", name=name, value=pose)
    H = pose.homogeneous
    if not np.all(np.isfinite(H)):
        raise NonFiniteError(name, H)
    _check_rotation(H.ravel().tolist(), pose, name)
    return pose


def _vector(x: Any, size: int, name: str) -> np.ndarray:
    """``x`` itself when a contiguous float64 (size,) array, else :func:`as_real_array`."""
    if type(x) is np.ndarray and x.dtype is _F8 and x.shape == (size,) and x.flags.c_contiguous:
        return x
    return as_real_array(x, (size,), name)


def largest_input(cm: CheckedMeasurement) -> str:
    """The field of ``cm`` with the largest entry magnitude, e.g. ``"wrist_wrenches[1] (max |x| = 1e+300)"``."""
    fields: list[tuple[str, np.ndarray]] = [("object_twist", cm.object_twist), ("object_pose", cm.H)]
    groups: tuple[tuple[str, Sequence[np.ndarray]], ...] = (
        ("q", cm.q),
        ("v", cm.v),
        ("wrist_wrenches", cm.wrist_wrenches),
    )
    for name, arrays in groups:
        fields += [(f"{name}[{i}]", a) for i, a in enumerate(arrays)]
    name, arr = max(fields, key=lambda f: float(np.max(np.abs(f[1]))) if f[1].size else 0.0)
    return f"{name} (max |x| = {float(np.max(np.abs(arr))):.3g})"


class MeasurementChecker:
    """Checks measurements against one controller's layout and clock (module doc: the rules).

    Args:
        nq: Per arm, the configuration size.
        nv: Per arm, the velocity size.
        max_time_step: Largest accepted step from the last accepted time [s] (``math.inf`` disables the bound).

    Attributes:
        last_time: The last accepted time stamp [s], or None (none yet, or after :meth:`reset`).

    Raises:
        InvalidInputError: ``max_time_step`` not a number > 0.
    """

    def __init__(self, nq: Sequence[int], nv: Sequence[int], *, max_time_step: float = 1.0) -> None:
        try:
            step = float(max_time_step)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(
                f"max_time_step must be a number > 0 [s], got {max_time_step!r}", name="max_time_step"
            ) from e
        if not step > 0.0:
            raise InvalidInputError(
                f"max_time_step must be > 0 [s], got {max_time_step!r}", name="max_time_step", value=max_time_step
            )
        self.nq = tuple(int(k) for k in nq)
        self.nv = tuple(int(k) for k in nv)
        self._sq = tuple((k,) for k in self.nq)
        self._sv = tuple((k,) for k in self.nv)
        self.n = len(self.nq)
        self.max_time_step = step
        self.last_time: float | None = None

    def reset(self) -> None:
        """Forget the last accepted time (a new run may start anywhere)."""
        self.last_time = None

    def accept(self, t: float) -> None:
        """Commit ``t`` (a checked time) as the last accepted time: call once the tick has succeeded."""
        self.last_time = t

    # ---------------------------------------------------------------------------------------------- the check
    def time(self, t: Any) -> float:
        """``t`` as a float if it satisfies the clock rule, else raise (changes nothing).

        Raises:
            InvalidInputError: not a real scalar.
            TimeStampError: not finite, beyond :data:`MAX_ABS_TIME`, or not in (last, last + max_time_step].
        """
        if type(t) is not float:
            if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer, np.floating)):
                raise InvalidInputError(f"t: expected a real scalar time [s], got {t!r}", name="t", value=t)
            t = float(t)
        last = self.last_time
        if not math.isfinite(t) or abs(t) > MAX_ABS_TIME:
            raise TimeStampError(f"t = {t!r} is not a finite time within +-{MAX_ABS_TIME:g} s", t, last)
        if last is not None:
            dt = t - last
            if not dt > 0.0:
                raise TimeStampError(f"t = {t!r} is not after the last accepted time (repeated or backward)", t, last)
            if dt > self.max_time_step:
                raise TimeStampError(
                    f"t = {t!r} is {dt:.6g} s after the last accepted time, more than max_time_step = "
                    f"{self.max_time_step:g} s",
                    t,
                    last,
                )
        return t

    def _per_arm(self, values: Any, name: str, sizes: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """One checked vector per arm (the slow path: conversions and the error that names the arm)."""
        try:
            k = len(values)
        except TypeError as e:
            raise InvalidInputError(
                f"{name}: expected one array per arm ({self.n}), got {values!r}", name=name, value=values
            ) from e
        if k != self.n or isinstance(values, (str, bytes)):
            raise InvalidInputError(
                f"measurement must hold {self.n} arms' q, v and wrist wrenches; {name} has {k} entries",
                name=name,
                value=values,
            )
        return tuple([_vector(x, s, f"{name}[{i}]") for i, (x, s) in enumerate(zip(values, sizes))])

    def _fast(self, q: Any, v: Any, ws: Any) -> bool:
        """Whether q, v and the wrenches are already what the checked measurement holds (the simulator's case).

        (q and v need only be float64 of the right shape, since :meth:`mic_pin.core.arm.Arm.update` copies them;
        the wrenches go to the compiled kernel as they are: C-contiguous float64 arrays.)
        """
        tq, tv, tw = type(q), type(v), type(ws)
        if not ((tq is list or tq is tuple) and (tv is list or tv is tuple) and (tw is list or tw is tuple)):
            return False
        n = self.n
        if len(q) != n or len(v) != n or len(ws) != n:
            return False
        try:
            for x, y, w, sq, sv in zip(q, v, ws, self._sq, self._sv):
                if (
                    x.dtype is not _F8
                    or y.dtype is not _F8
                    or type(w) is not np.ndarray
                    or w.dtype is not _F8
                    or x.shape != sq
                    or y.shape != sv
                    or w.shape != _S6
                    or not w.flags.c_contiguous
                ):
                    return False
        except AttributeError:  # not arrays
            return False
        return True

    def check(self, meas: Any, *, finite: bool = True) -> CheckedMeasurement:
        """The measurement checked and converted (raises on the first broken rule; changes nothing).

        Args:
            meas: The measurement.
            finite: Also check that every value is finite (default). A caller whose output is non-finite
                whenever an input is (MIC's compiled tick) may defer it to :meth:`finite` on a non-finite output.

        Raises:
            InvalidInputError, ShapeError, NonFiniteError, TimeStampError: see the module doc.
        """
        try:
            t, q, v, pose, twist, ws = _fields(meas)
        except AttributeError as e:
            raise InvalidInputError(f"measurement: not a Measurement ({e})", name="measurement", value=meas) from e
        last = self.last_time
        if not (type(t) is float and last is not None and last < t <= MAX_ABS_TIME and t - last <= self.max_time_step):
            t = self.time(t)  # (the first tick, another type, or a broken rule: the full check)
        if not self._fast(q, v, ws):
            q = self._per_arm(q, "q", self.nq)
            v = self._per_arm(v, "v", self.nv)
            ws = self._per_arm(ws, "wrist_wrenches", (6,) * self.n)
        if not (type(twist) is np.ndarray and twist.dtype is _F8 and twist.shape == _S6 and twist.flags.c_contiguous):
            twist = as_real_array(twist, _S6, "object_twist")
        if not isinstance(pose, pin.SE3):
            raise InvalidInputError(
                f"object_pose: expected a pinocchio.SE3, got {type(pose).__name__}", name="object_pose", value=pose
            )
        H = pose.homogeneous
        h = H.ravel().tolist()
        cm = _new(CheckedMeasurement, (t, q, v, pose, H, twist, ws, finite))
        if finite:
            self.finite(cm, h)
        try:
            _check_rotation(h, pose)
        except InvalidInputError:
            if not finite:  # a non-finite entry is reported as such, whether the check was deferred or not
                _raise_non_finite(q, v, ws, twist, H)
            raise
        return cm

    def check_plain(self, meas: Any) -> CheckedMeasurement | None:
        """The contract's cheap half, for a caller that checks the per-arm arrays and the rotation itself.

        In the plain case (a float time that keeps the clock rule after an accepted one, a C-contiguous float64
        (6,) object twist, a ``pin.SE3`` pose), the measurement with its per-arm arrays (q, v, wrist wrenches)
        passed through unchecked, the object rotation unchecked, the finiteness check deferred; else None. The
        caller (:meth:`controllers.native.ArmPacker.check_and_pack`) then checks those itself, at least as
        strictly as :meth:`check` (one C-contiguous float64 vector of the right size per arm in a list or tuple,
        the rotation test of :data:`ROTATION_TOLERANCE` in the same arithmetic), and runs :meth:`check` on
        anything else, which raises or converts: the checked measurement is the same either way.
        """
        try:
            t, q, v, pose, twist, ws = _fields(meas)
        except AttributeError:
            return None
        last = self.last_time
        if not (
            type(t) is float
            and last is not None
            and last < t <= MAX_ABS_TIME
            and t - last <= self.max_time_step
            and type(twist) is np.ndarray
            and twist.dtype is _F8
            and twist.shape == _S6
            and twist.flags.c_contiguous
            and type(pose) is pin.SE3
        ):
            return None
        return _new(CheckedMeasurement, (t, q, v, pose, pose.homogeneous, twist, ws, False))

    @staticmethod
    def finite(cm: CheckedMeasurement, h: list[float] | None = None) -> None:
        """Raise NonFiniteError naming the first non-finite field of ``cm`` (``h``: its pose entries, if at hand).

        The Python sum of the entries is NaN or inf when an entry is (or when huge entries overflow it: then look
        closer before raising); a few float sums cost less than any numpy reduction at these sizes.
        """
        tot = sum(cm.object_twist.tolist()) + sum(cm.H.ravel().tolist() if h is None else h)
        for a in cm.q:
            tot += sum(a.tolist())
        for a in cm.v:
            tot += sum(a.tolist())
        for a in cm.wrist_wrenches:
            tot += sum(a.tolist())
        if not math.isfinite(tot):
            _raise_non_finite(cm.q, cm.v, cm.wrist_wrenches, cm.object_twist, cm.H)


#: a measurement's fields in CheckedMeasurement order, less the homogeneous pose (AttributeError: one missing)
_fields = operator.attrgetter("t", "q", "v", "object_pose", "object_twist", "wrist_wrenches")


def _raise_non_finite(
    qs: Sequence[np.ndarray], vs: Sequence[np.ndarray], ws: Sequence[np.ndarray], tw: np.ndarray, H: np.ndarray
) -> None:
    """Raise NonFiniteError naming the first non-finite field (return when all are finite: a sum overflowed)."""
    fields: list[tuple[str, np.ndarray]] = []
    groups: tuple[tuple[str, Sequence[np.ndarray]], ...] = (("q", qs), ("v", vs), ("wrist_wrenches", ws))
    for name, arrays in groups:
        fields += [(f"{name}[{i}]", a) for i, a in enumerate(arrays)]
    fields += [("object_twist", tw), ("object_pose", H)]
    for name, arr in fields:
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(name, arr)


def _check_rotation(h: list[float], pose: pin.SE3, name: str = "object_pose") -> None:
    """Raise unless the rotation (rows h[0:3], h[4:7], h[8:11] of the homogeneous matrix) is a proper rotation.

    The rows a, b, c: |a|^2 - 1, |b|^2 - 1, a.b and every component of c - a x b within :data:`ROTATION_TOLERANCE`
    (orthonormal rows a, b and c = a x b: exactly the rotations, det +1 included).
    """
    a0, a1, a2, _, b0, b1, b2, _, c0, c1, c2 = h[:11]
    tol = ROTATION_TOLERANCE
    if (
        abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0) > tol
        or abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0) > tol
        or abs(a0 * b0 + a1 * b1 + a2 * b2) > tol
        or abs(c0 - (a1 * b2 - a2 * b1)) > tol
        or abs(c1 - (a2 * b0 - a0 * b2)) > tol
        or abs(c2 - (a0 * b1 - a1 * b0)) > tol
    ):
        raise InvalidInputError(
            f"{name}: rotation is not orthonormal with det +1 within {tol:g}: {pose.rotation!r}", name=name, value=pose
        )
