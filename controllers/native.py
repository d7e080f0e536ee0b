"""The arms' update for a compiled tick: one native (C++) call for every arm, or the Python loop.

Every compiled tick (MIC, OIC, per-arm impedance) starts by moving each arm to its measured state and packing
what the kernel reads into its input ``x`` (:attr:`controllers.mic_layout.KernelLayout.inputs`): the wrist
wrenches, then per arm the EE placement, the task rows of J, C, H^-1, the task rows of dJ/dt q_dot, q and v.
:class:`ArmPacker` does it one of two ways:

- ``"native"``: one call of ``controllers._arm_batch.ArmBatch.update`` (C++, built at install when asked:
  ``MIC_PIN_NATIVE=1 pip install ...``, see :mod:`mic_pin.native_build`), which runs, per arm, the Pinocchio
  calls of :meth:`mic_pin.core.arm.Arm.update` (``computeAllTerms``, the EE placement, its Jacobian and classical
  acceleration in ``LOCAL_WORLD_ALIGNED``, the sparse Cholesky and H^-1) on its own copy of the arm's model and
  writes the fields at their offsets in ``x``. The same Eigen and Pinocchio code with the same flags as the ``pin``
  wheel: the fields equal the Python path's bit for bit (``tests/test_native.py``). The arms themselves are then
  deferred (:meth:`~mic_pin.core.arm.Arm.defer_update`): their attributes are computed on first read, so a reader
  (a torque-limited internal-force solver, a user's diagnostics) sees the tick's state and a tick that reads
  nothing pays nothing;
- ``"python"``: :meth:`~mic_pin.core.arm.Arm.update` per arm and one ``np.concatenate`` into ``x``.

The native module is used unless ``MIC_PIN_NATIVE=0`` (or ``false``, ``no``, ``off``) is set at run time, it was
not built (no compiler, headers or build requirements at install: the build only warns), or it was built against
another Pinocchio than the one imported (:func:`mic_pin.native.load`: the models cross into C++ as Pinocchio text
archives). Each controller
records the choice in ``arm_update`` (``"native"``, ``"python"``) and the reason for ``"python"`` in
``arm_update_reason``.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

import mic_pin.native
from controllers.fast_path import write_posture_errors
from mic_pin.core.control import Measurement
from mic_pin.core.measurement_check import ROTATION_TOLERANCE as _TOL
from mic_pin.core.measurement_check import CheckedMeasurement, MeasurementChecker

__all__ = ["FIELDS", "ArmPacker", "load"]

#: The packed fields of one arm, in :attr:`mic_pin.core.arm.Arm.kinematics_fields` order (the layout's slot names).
FIELDS = ("HE", "J", "C", "HI", "DJ", "Q", "V")


def load() -> tuple[ModuleType | None, str | None]:
    """The native module and None, or None and the reason it is not used (see the module doc)."""
    return mic_pin.native.load("controllers._arm_batch", "the native arm update")


class ArmPacker:
    """Moves a compiled tick's arms to the measured state and packs the kernel's input (see the module doc).

    Args:
        slots: The controller's arm slots (``slot.arm``: the :class:`~mic_pin.core.arm.Arm`), in arm order.
        inputs: The layout of the input (``inputs["W0"]``, ``inputs["HE0"]``, ... ``inputs["FILTER"]``).
        x: The input buffer (C-contiguous float64, ``inputs.size``), written in place every tick.
        postures: Arms whose posture error is written in place of q (:func:`controllers.fast_path.write_posture_errors`,
            after the fields).
        native: Use the native module when it loads (default); False: the Python loop.

    Attributes:
        backend: ``"native"`` or ``"python"``.
        reason: Why ``"python"`` (None on ``"native"``).
    """

    def __init__(
        self, slots: Sequence[Any], inputs: Any, x: np.ndarray, postures: Sequence[int] = (), *, native: bool = True
    ) -> None:
        self.slots = list(slots)
        self.arms = [s.arm for s in self.slots]
        self.inputs = inputs
        self.postures = tuple(postures)
        self.x = x
        self._x_main = x[: inputs["FILTER"].start]
        self.backend = "python"
        self.reason: str | None = "native=False"
        self._batch: Any = None
        if not native:
            return
        mod, self.reason = load()
        if mod is None:
            return
        n = len(self.arms)
        offsets = [tuple(inputs[f"{f}{i}"].start for f in FIELDS) for i in range(n)]
        self._batch = mod.ArmBatch(
            [mic_pin.native.model_archive(a.model) for a in self.arms],
            [int(a.ee_frame_id) for a in self.arms],
            [[int(r) for r in a.rows] for a in self.arms],
            offsets,
            [inputs[f"W{i}"].start for i in range(n)],
        )
        # what each arm is deferred to: views of q and v in x, except where x holds a posture error instead of q
        self._views = [
            (a, None if i in postures else x[inputs[f"Q{i}"]], x[inputs[f"V{i}"]]) for i, a in enumerate(self.arms)
        ]
        self.backend, self.reason = "native", None

    def check_and_pack(self, checker: MeasurementChecker, meas: Measurement) -> CheckedMeasurement:
        """``checker.check(meas, finite=False)``, then :meth:`pack`: the checked measurement.

        On the native update the plain case is checked in the native call: the per-arm arrays and the object
        rotation (:meth:`~mic_pin.core.measurement_check.MeasurementChecker.check_plain`); anything else runs the
        full check, which raises (changing nothing) or converts.

        Raises:
            InvalidInputError: the measurement breaks its contract (see
                :mod:`mic_pin.core.measurement_check`).
        """
        if self._batch is not None:
            cm = checker.check_plain(meas)
            if cm is not None and not self._batch.update_plain(cm.q, cm.v, self.x, cm.wrist_wrenches, cm.H, _TOL):
                self._defer(cm.q)
                if self.postures:
                    write_posture_errors(self.slots, self.postures, cm.q, self.x, self.inputs)
                return cm
        cm = checker.check(meas, finite=False)
        self.pack(cm)
        return cm

    def _defer(self, qs: Sequence[np.ndarray]) -> None:
        """Defer each arm's update to this tick's state (:meth:`~mic_pin.core.arm.Arm.defer_update`).

        An arm still deferred to this packer's views of x needs nothing: x now holds the new state.
        """
        for (arm, qx, vx), q in zip(self._views, qs):
            d = arm.deferred
            if qx is None:
                arm.defer_update(q.copy(), vx)  # (x holds the posture error: q itself is kept)
            elif d is None or d[0] is not qx:
                arm.defer_update(qx, vx)

    def pack(self, cm: CheckedMeasurement) -> None:
        """Move every arm to ``cm``'s state and write the wrenches and the arms' fields into the input."""
        if self._batch is None:
            parts = list(cm.wrist_wrenches)
            for arm, q, v in zip(self.arms, cm.q, cm.v):
                arm.update(q, v, check_finite=False)  # checked
                He, J, C, Hi, dJ, qa, va = arm.kinematics_fields
                parts += (He.ravel(), J.ravel(), C, Hi.ravel(), dJ, qa, va)
            np.concatenate(parts, out=self._x_main)
        else:
            self._batch.update(cm.q, cm.v, self.x, cm.wrist_wrenches)
            self._defer(cm.q)
        if self.postures:  # (arms with a continuous joint, say: their posture error computed here)
            write_posture_errors(self.slots, self.postures, cm.q, self.x, self.inputs)
