"""What the controller is given: the wrist wrenches of the grasps and the (optionally noisy) sensor readings.

At each control tick the sensors read the state *before* the new command acts: the wrist wrenches of rigid /
pivot grasps come from the constraint forces ``data.lambda_c`` at the current state under the torque applied just
before the tick (:meth:`MeasurementModel.constraint_wrenches`); those of compliant grasps from the spring-damper
(:class:`mic_pin.sim.forces.Interaction`). The controller receives a :class:`mic_pin.core.control.Measurement`
(:meth:`MeasurementModel.measure`) and never the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.control import Measurement
from mic_pin.sim.forces import Interaction
from mic_pin.sim.kernels import checked_call, constraint_wrenches, entry_point
from mic_pin.sim.model import PlantModel
from mic_pin.sim.rotations import Rot9, compose
from mic_pin.sim.scene import Scene
from mic_pin.sim.sensors import Sensors

_constraint_wrenches = checked_call(constraint_wrenches)  # (ahead of time where the types allow)

__all__ = ["MeasurementModel", "WrenchConstants"]

_copy = np.ndarray.copy


class WrenchConstants(NamedTuple):
    """Per grasp constraint (in the plant's order), what turns its multipliers into a sensed wrist wrench.

    Attributes:
        grasp_rotations: (C, 9) the grasp frame's rotation in the object frame, row-major (zeros where identity).
        rotated: (C,) whether that rotation is not the identity.
        six_d: (C,) a 6-D (rigid) constraint, else 3-D (pivot).
        rows: (C,) its first row in ``data.lambda_c``.
        arms: The arm of each constraint.
    """

    grasp_rotations: np.ndarray
    rotated: np.ndarray
    six_d: np.ndarray
    rows: np.ndarray
    arms: list[int]


class MeasurementModel:
    """Wrist wrenches from the constraint forces, and the measurement the sensors make of a state.

    Args:
        plant: The combined model (``data.lambda_c`` and the constraint datas are read after each dynamics call).
        scene: The scene (the grasp placements).
        sensors: The sensor models (noise).
        compiled: The wrist wrenches through the compiled kernel
            (:func:`mic_pin.sim.kernels.constraint_wrenches`); False: the Python reference (the same numbers).
    """

    def __init__(self, plant: PlantModel, scene: Scene, sensors: Sensors, compiled: bool = True) -> None:
        self.plant = plant
        self.sensors = sensors
        self._noisy = sensors.noise.active
        self._q_index = [a.q_index for a in plant.arms]
        self._v_index = [a.v_index for a in plant.arms]
        self._arms = range(len(plant.arms))
        # per constraint: arm, first row in lambda_c, the grasp rotation (None: identity), 6-D, its data
        self._cinfo: list[tuple[int, int, Rot9 | None, bool, Any]] = []
        for arm, row, cm, cd in zip(
            plant.constraint_grasps, plant.constraint_rows, plant.constraint_models, plant.constraint_datas
        ):
            R = scene.grasps[arm].placement.rotation
            G = None if np.array_equal(R, np.eye(3)) else tuple(float(x) for x in R.reshape(-1))
            self._cinfo.append((arm, row, G, cm.type == pin.ContactType.CONTACT_6D, cd))
        self.compiled = bool(compiled)
        info = self._cinfo
        self._k_grot = np.array([g if g is not None else (0.0,) * 9 for _, _, g, _, _ in info]).reshape(-1, 9)
        self._k_rotated = np.array([g is not None for _, _, g, _, _ in info], dtype=bool)
        self._k_six = np.array([six for _, _, _, six, _ in info], dtype=bool)
        self._k_rows = np.array([row for _, row, _, _, _ in info], dtype=np.int64)
        self._k_err = np.zeros((len(info), 6))
        self._k_out = np.zeros((len(info), 6))
        self._k_arms = [arm for arm, _, _, _, _ in info]
        self._k_datas = [cd for _, _, _, _, cd in info]
        # persistent views of data.lambda_c and of each constraint's contact_placement_error (Pinocchio returns
        # references into its datas, which the dynamics calls overwrite in place): no binding call per tick
        self._k_lambda: np.ndarray | None = plant.data.lambda_c
        self._k_err_views: list[np.ndarray] | None = [cd.contact_placement_error.vector for cd in self._k_datas]
        if not np.shares_memory(self._k_lambda, plant.data.lambda_c):  # no constraint rows (or a copy)
            self._k_lambda = None
        if not all(
            np.shares_memory(e, cd.contact_placement_error.vector) for e, cd in zip(self._k_err_views, self._k_datas)
        ):  # pragma: no cover - copies, not views
            self._k_err_views = None

    @property
    def wrench_constants(self) -> WrenchConstants:
        """The constant inputs of :func:`mic_pin.sim.kernels.constraint_wrenches` for this plant (copies)."""
        return WrenchConstants(
            self._k_grot.copy(), self._k_rotated.copy(), self._k_six.copy(), self._k_rows.copy(), list(self._k_arms)
        )

    def constraint_wrenches(self, R_o: Rot9, out: dict[int, np.ndarray]) -> tuple[float, float]:
        """Constraint wrenches on the object, world-aligned at the EE origin, into ``out`` (per arm).

        Returns the largest grasp residual (position [m], rotation [rad]). ``R_o``: the object rotation, row-major.

        ``lambda_c`` is the wrench on the object in the grasp frame at the grasp origin; its moment is carried to
        the EE origin, which differs from the grasp origin by the constraint residual only (Pinocchio's
        ``contact_placement_error``, whose linear part is R_gᵀ (p_grasp - p_EE) to first order).
        """
        if not self.compiled:
            return self._reference_wrenches(R_o, out)
        return self._compiled_wrenches(R_o, out, _constraint_wrenches)

    def owned_wrenches(self) -> Callable[[Rot9, dict[int, np.ndarray]], tuple[float, float]]:
        """:meth:`constraint_wrenches` for the plant's own object rotation: the compiled kernel at its entry point.

        The same numbers, without the type check of every kernel call (:func:`mic_pin.sim.kernels.entry_point`):
        ``R_o`` must be a tuple of 9 Python floats (:attr:`mic_pin.sim.forces.Interaction.R` is), which the closure
        does not check. :meth:`constraint_wrenches` itself when not compiled.
        """
        if not self.compiled:
            return self.constraint_wrenches
        lam = self.plant.data.lambda_c if self._k_lambda is None else self._k_lambda
        kernel = entry_point(
            constraint_wrenches, np.ascontiguousarray(lam, dtype=float), (0.0,) * 9, self._k_grot, self._k_rotated,
            self._k_six, self._k_rows, self._k_err, self._k_out,
        )  # fmt: skip
        compiled = self._compiled_wrenches

        def wrenches(R_o: Rot9, out: dict[int, np.ndarray]) -> tuple[float, float]:
            return compiled(R_o, out, kernel)

        return wrenches

    def _compiled_wrenches(
        self, R_o: Rot9, out: dict[int, np.ndarray], kernel: Callable[..., tuple[float, float]]
    ) -> tuple[float, float]:
        """:meth:`constraint_wrenches` through the compiled ``kernel`` (type-checked or at its entry point)."""
        err, wr, views, lam = self._k_err, self._k_out, self._k_err_views, self._k_lambda
        if views is not None:
            for c, e in enumerate(views):
                err[c] = e
        else:  # pragma: no cover - Pinocchio returned copies
            for c, cd in enumerate(self._k_datas):
                err[c] = cd.contact_placement_error.vector
        pos, rot = kernel(
            self.plant.data.lambda_c if lam is None else lam,
            R_o,
            self._k_grot,
            self._k_rotated,
            self._k_six,
            self._k_rows,
            err,
            wr,
        )
        out.update(zip(self._k_arms, wr.copy()))  # one copy for all arms: each arm's wrench is a row of it
        return pos, rot

    def _reference_wrenches(self, R_o: Rot9, out: dict[int, np.ndarray]) -> tuple[float, float]:
        """:meth:`constraint_wrenches` in Python (the kernel's reference)."""
        lam = self.plant.data.lambda_c.tolist()
        pos = rot = 0.0
        for arm, row, G, is6, cd in self._cinfo:  # 3-vector algebra inline: this runs at every control tick
            R00, R01, R02, R10, R11, R12, R20, R21, R22 = R_o if G is None else compose(R_o, G)
            l0, l1, l2 = lam[row : row + 3]
            f0, f1, f2 = (
                R00 * l0 + R01 * l1 + R02 * l2,
                R10 * l0 + R11 * l1 + R12 * l2,
                R20 * l0 + R21 * l1 + R22 * l2,
            )
            e0, e1, e2, e3, e4, e5 = cd.contact_placement_error.vector.tolist()
            dx, dy, dz = (
                R00 * e0 + R01 * e1 + R02 * e2,
                R10 * e0 + R11 * e1 + R12 * e2,
                R20 * e0 + R21 * e1 + R22 * e2,
            )
            pos = max(pos, math.sqrt(dx * dx + dy * dy + dz * dz))
            n0, n1, n2 = dy * f2 - dz * f1, dz * f0 - dx * f2, dx * f1 - dy * f0
            if is6:
                l3, l4, l5 = lam[row + 3 : row + 6]
                n0 += R00 * l3 + R01 * l4 + R02 * l5
                n1 += R10 * l3 + R11 * l4 + R12 * l5
                n2 += R20 * l3 + R21 * l4 + R22 * l5
                rot = max(rot, math.sqrt(e3 * e3 + e4 * e4 + e5 * e5))
            out[arm] = np.array([f0, f1, f2, n0, n1, n2])
        return pos, rot

    def constraint_residual(self) -> tuple[float, float]:
        """Largest grasp residual (position [m], rotation [rad]) at the last dynamics evaluation."""
        pos, rot = 0.0, 0.0
        for k, c in enumerate(self.plant.constraint_models):
            cd = self.plant.constraint_datas[k]
            pos = max(pos, float(np.linalg.norm(cd.oMc1.translation - cd.oMc2.translation)))
            if c.type == pin.ContactType.CONTACT_6D:
                rot = max(rot, float(np.linalg.norm(pin.log3(cd.oMc1.rotation.T @ cd.oMc2.rotation))))
        return pos, rot

    def measure(
        self, t: float, q: np.ndarray, v: np.ndarray, frc: Interaction, wrist_true: dict[int, np.ndarray]
    ) -> Measurement:
        """The controller's :class:`~mic_pin.core.control.Measurement` of the state (q, v) at time ``t`` [s].

        Args:
            t: Time [s].
            q: Combined configuration.
            v: Combined velocity.
            frc: The interaction at (q, v) (object pose and twist).
            wrist_true: Per arm, the true wrist wrench (f, n) on the object, world-aligned at the EE origin.
        """
        n = len(self._q_index)
        if not self._noisy:  # (map rather than comprehensions: no function frame each)
            return Measurement(
                t,
                list(map(q.copy().__getitem__, self._q_index)),
                list(map(v.copy().__getitem__, self._v_index)),
                frc.oMo,
                frc.twist.copy(),
                list(map(_copy, map(wrist_true.__getitem__, self._arms))),
            )
        qs, vs = [], []
        for iq, iv in zip(self._q_index, self._v_index):
            qm, vm = self.sensors.joints(q[iq], v[iv])
            qs.append(qm)
            vs.append(vm)
        pose, twist = self.sensors.object(frc.oMo, frc.twist, self.plant.planar)
        wr = [self.sensors.wrench(wrist_true[i]) for i in range(n)]
        return Measurement(t=t, q=qs, v=vs, object_pose=pose, object_twist=twist, wrist_wrenches=wr)
