"""Multiple Impedance Control (MIC), the paper's eqs. (19)-(24) with (11), for n arms.

Object level (the required EE wrenches, (20)):

.. math::
    \\ddot x_{cmd} = \\ddot x_{des} + M_{des}^{-1}(k_d \\dot e + k_p e + \\hat F_c), \\qquad
    F_{e,req} = G^\\# \\{M \\ddot x_{cmd} + F_\\omega - (\\hat F_c + F_o)\\} + (1 - G^\\# G) F_{int}

EE level, arm i ((21), (24b), (11)), on the arm's task rows at its EE origin (world-aligned):

.. math::
    \\tilde Q_f = F_{e,req}^{(i)}, \\qquad
    \\tilde Q_m = \\Lambda_i M_{des}^{-1}[M_{des} \\ddot{\\tilde x}_{des} + k_d \\dot{\\tilde e} + k_p \\tilde e
    + \\hat F_c] + \\tilde C_i, \\qquad
    \\tau_i = J_i^T(\\tilde Q_m + \\tilde Q_f) + N_i \\tau_0

Choices made explicit:

- the EE impedance uses the object gains restricted to the arm's task rows. For its contact term the paper's
  literal (24b) (``ee_contact_term="object"``) is **the same contact wrench estimate F_c_hat = (f_c, n_c) at
  the object CoM**, restricted to those rows (force rows: f_c, angular rows: n_c). With rigid grasps, block-diagonal
  gains with the same ratios M_des^-1 k for the linear and angular blocks, and a contact wrench with no moment about
  the CoM, every EE's commanded acceleration is then the rigid-body image of the object's, so (26) holds for the
  object and every EE (with exact models and F_c) up to terms of second order in the errors. A contact moment n_c
  breaks that: the object's angular impedance turns it, which moves EE i by (M_rot^-1 n_c) x r_i, a term the EE's
  linear rows do not command. ``ee_contact_term="rigid_image"`` (the default) uses instead the rigid-body image
  F_c(i) = M_des,i Gamma_i(M_des^-1 F_c_hat) with Gamma_i(a, alpha) = (a + alpha x r_i, alpha), which keeps every EE
  command consistent with the object's whatever n_c (then (26) holds for EE i with F_c(i) in place of F_c).
- the EE references come from the object reference through the grasp constraints (25)
  (:func:`mic_pin.trajectory.ee_reference`); orientation errors are ``log3(R_des R^T)`` (EE twist coordinates),
  whatever the object coordinates.
- a pivot grasp passes forces only: Q_f has zero torque rows at the grasp point.
- F_int (stacked grasp components, in the grasp frames) enters through an :class:`InternalForceSolver`
  (default :class:`MinimumNormSolver`, the paper's (20)); the QP of :mod:`mic_pin.internal_forces` can be plugged
  in there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.base import (
    ImpedanceGains,
    InternalForceRequest,
    InternalForceSolver,
    MinimumNormSolver,
    PostureTask,
    as_internal_force,
    check_measurement,
    ee_errors,
    finite_torques,
    make_slots,
    null_space_torque,
    shift_to_ee,
    trajectory_check,
)
from mic_pin.arm import Arm
from mic_pin.control import ControlOutput, Measurement
from mic_pin.estimation import ContactForceEstimator, ee_wrench_on_object, make_estimator
from mic_pin.exceptions import InvalidInputError
from mic_pin.grasp import Grasp
from mic_pin.grasp_matrix import GraspMap, GraspMatrix
from mic_pin.payload import Coordinates, ObjectModel, ObjectTask, Payload
from mic_pin.trajectory import Reference, Trajectory

__all__ = ["MIC", "ObjectLevelController"]


class ObjectLevelController:
    """Shared object-level machinery of MIC and OIC (object model, grasp map, estimator, F_e,req).

    Args:
        arms: The controller's arm models, one per arm (index = ``Grasp.arm``).
        payload: The object as the controller believes it (may be wrong on purpose).
        grasps: One grasp per arm.
        trajectory: Object reference, ``sample(t) -> Reference``.
        gains: Object impedance (M_des, k_d, k_p) on the object task rows (6 full, 3 planar).
        task: Object task, ``"full"`` or ``"planar"``.
        coordinates: ``"angular"`` (default) or ``"euler"`` object orientation coordinates.
        estimator: Contact-force estimator (instance or name, see :func:`mic_pin.estimation.make_estimator`).
        gravity: Gravity [m/s^2] for the object's weight in F_o.
        external_wrench: Further known constant object wrench at the CoM (world) in F_o.
        weights: Task weighting W of G# (18).
        internal_force: F_int: None, a constant stacked vector, or ``f(t)``.
        internal_force_solver: Maps the required object wrench to F_e (default: :class:`MinimumNormSolver`).
        posture: Null-space posture task(s) for redundant arms.

    Raises:
        NotPositiveDefiniteError: gains violate (32) (from :class:`ImpedanceGains`).
        InvalidInputError: inconsistent arms, grasps, tasks or inputs.
    """

    name = "object_level"

    def __init__(
        self,
        arms: Sequence[Arm],
        payload: Payload,
        grasps: Sequence[Grasp],
        trajectory: Trajectory,
        gains: ImpedanceGains,
        *,
        task: ObjectTask = "full",
        coordinates: Coordinates = "angular",
        estimator: str | ContactForceEstimator | None = None,
        gravity: Any = (0.0, 0.0, -9.81),
        external_wrench: Any = None,
        weights: Any = None,
        internal_force: np.ndarray | Callable[[float], Any] | None = None,
        internal_force_solver: InternalForceSolver | None = None,
        posture: PostureTask | Sequence[PostureTask | None] | None = None,
    ) -> None:
        if not isinstance(gains, ImpedanceGains):
            raise InvalidInputError("gains must be an ImpedanceGains", name="gains", value=gains)
        self.arms = list(arms)
        self.slots, self.grasps = make_slots(self.arms, grasps, gains, task, posture)
        self.gains = gains
        self.object_model = ObjectModel(payload, coordinates=coordinates, task=task, gravity=gravity,
                                        external_wrench=external_wrench)
        self.grasp_map = GraspMap(self.grasps, task=task, weights=weights)
        self.trajectory = trajectory_check(trajectory)
        self.estimator = make_estimator(estimator)
        self.internal_force_solver: InternalForceSolver = internal_force_solver or MinimumNormSolver()
        self._f_int = as_internal_force(internal_force, self.grasp_map.k)
        self._Minv, self._Kd, self._Kp = gains.matrices()
        self._euler = coordinates == "euler"
        self.n = len(self.arms)

    def reset(self) -> None:
        """Forget the estimator's histories."""
        self.estimator.reset()

    # ------------------------------------------------------------------------------------------------------------
    def _object_level(self, meas: Measurement) -> tuple[Reference, Any, GraspMatrix, np.ndarray, np.ndarray,
                                                        np.ndarray, np.ndarray]:
        """Update models, then (ref, error, G, F_c_hat, xdd_cmd, F_e_req, measured EE wrench at CoM)."""
        check_measurement(meas, self.n)
        obj = self.object_model
        obj.update(meas.object_pose, meas.object_twist)
        for arm, q, v in zip(self.arms, meas.q, meas.v):
            arm.update(q, v)
        ref = self.trajectory.sample(meas.t)
        err = obj.error(ref.position, ref.rotation, ref.twist, ref.acceleration)
        gm = self.grasp_map.update(meas.object_pose, obj.S if self._euler else None)
        w_meas = ee_wrench_on_object(meas.wrist_wrenches, [a.pose.translation for a in self.arms], obj.position)
        Fc = self.estimator.estimate(meas.t, obj, w_meas, err.xdd_des, meas)
        xdd_cmd = err.xdd_des + self._Kd @ err.e_dot + self._Kp @ err.e + self._Minv @ Fc
        wrench = obj.M @ xdd_cmd + obj.F_omega - Fc - obj.F_o
        f_e = self.internal_force_solver.solve(InternalForceRequest(
            wrench=wrench, grasp=gm, f_int=self._f_int(meas.t), arms=self.arms, object_model=obj, measurement=meas))
        self.estimator.observe_command(xdd_cmd)
        return ref, err, gm, Fc, xdd_cmd, f_e, w_meas

    def _required_ee_wrenches(self, gm: GraspMatrix, f_e: np.ndarray) -> list[np.ndarray]:
        """Per arm, Q_f: the required wrench on its task rows at its EE origin (world-aligned)."""
        p_obj = self.object_model.position
        out = []
        for i, s in enumerate(self.slots):
            w_g = gm.bases[i] @ f_e[gm.slices[i]]
            w = shift_to_ee(w_g, p_obj + gm.lever_arms[i], s.arm.pose.translation)
            out.append(w if s.full else w[s.rows6])
        return out

    def _internal_force(self, gm: GraspMatrix, meas: Measurement) -> float:
        """Norm of the internal (null-space) part of the measured EE wrenches, in grasp components."""
        p_obj = self.object_model.position
        comps = []
        for i, s in enumerate(self.slots):
            w = np.asarray(meas.wrist_wrenches[i], dtype=float)
            w_g = shift_to_ee(w, s.arm.pose.translation, p_obj + gm.lever_arms[i])
            comps.append(gm.bases[i].T @ w_g)
        f = np.concatenate(comps)
        return float(np.linalg.norm(gm.project(f)))

    def _null_space(self, i: int, tau: np.ndarray) -> np.ndarray:
        return null_space_torque(self.slots[i], tau)


class MIC(ObjectLevelController):
    """Multiple Impedance Control: object impedance via F_e,req plus each EE's own impedance (see module doc).

    Arguments as :class:`ObjectLevelController`, plus ``ee_contact_term``: ``"rigid_image"`` (default: the
    rigid-body image of M_des^-1 F_c_hat at each EE, consistent with the object's command) or ``"object"`` (the
    paper's literal (24b): the object's F_c_hat on the EE rows). Both agree when the contact wrench has no moment
    about the CoM (the paper's examples).

    Diagnostics (recorded by the simulator as ``ctrl/<name>``): ``e``, ``e_dot`` (object error, model
    coordinates), ``xdd_cmd``, ``F_c_hat`` (model coordinates), ``F_e_req`` (stacked grasp components),
    ``ee_error{i}``, ``ee_error_dot{i}`` (arm task rows), ``Q_f{i}``, ``internal_force`` (norm of the internal
    part of the measured wrist wrenches [N, N m]).
    """

    name = "mic"

    def __init__(self, *args: Any, ee_contact_term: str = "rigid_image", **kwargs: Any) -> None:
        if ee_contact_term not in ("object", "rigid_image"):
            raise InvalidInputError(f"unknown ee_contact_term {ee_contact_term!r}; valid: 'object', 'rigid_image'",
                                    name="ee_contact_term", value=ee_contact_term)
        super().__init__(*args, **kwargs)
        self.ee_contact_term = ee_contact_term
        self._Mdes6 = np.zeros((6, 6))
        rows = self.object_model.rows
        self._Mdes6[np.ix_(rows, rows)] = self.gains.M_des

    def compute(self, measurement: Measurement) -> ControlOutput:
        """Joint torques for this tick.

        Raises:
            ControllerError: a non-finite torque.
            SingularityError: Euler coordinates at a singular attitude, or a rank-deficient grasp.
        """
        ref, err, gm, Fc, xdd_cmd, f_e, _ = self._object_level(measurement)
        Fc6 = Fc if (not self._euler and self.object_model.task == "full") else self.object_model.from_generalized(Fc)
        Qf = self._required_ee_wrenches(gm, f_e)
        image = self.ee_contact_term == "rigid_image"
        if image:
            dv_c = np.zeros(6)
            dv_c[self.object_model.rows] = self._Minv @ Fc  # M_des^-1 F_c_hat (physical rows when angular)
            if self._euler:
                dv_c[3:] = self.object_model.S @ dv_c[3:]
        taus = []
        diag: dict[str, np.ndarray] = {"e": err.e, "e_dot": err.e_dot, "xdd_cmd": xdd_cmd, "F_c_hat": Fc,
                                       "F_e_req": f_e}
        R_obj = ref.rotation
        r_all = [R_obj @ s.offset.translation for s in self.slots]
        w_d, al_d = ref.twist[3:], ref.acceleration[3:]
        for i, s in enumerate(self.slots):
            arm = s.arm
            r = r_all[i]
            wxr = _cross(w_d, r)
            tw6 = np.concatenate([ref.twist[:3] + wxr, w_d])
            acc6 = np.concatenate([ref.acceleration[:3] + _cross(al_d, r) + _cross(w_d, wxr), al_d])
            p_des = ref.position + r
            R_des = R_obj @ s.offset.rotation
            e, ed = ee_errors(s, p_des, R_des, tw6)
            acc = acc6 if s.full else acc6[s.rows6]
            if image:
                r_e = arm.pose.translation - self.object_model.position
                img = np.concatenate([dv_c[:3] + _cross(dv_c[3:], r_e), dv_c[3:]])
                xdd = acc + s.Kd @ ed + s.Kp @ e + (img if s.full else img[s.rows6])
            else:
                fc = Fc6 if s.full else Fc6[s.rows6]
                xdd = acc + s.Kd @ ed + s.Kp @ e + s.Minv @ fc
            Qm = arm.Lambda @ xdd + arm.C_tilde
            tau = arm.J.T @ (Qm + Qf[i])
            tau = self._null_space(i, tau)
            taus.append(tau)
            diag[f"ee_error{i}"] = e
            diag[f"ee_error_dot{i}"] = ed
            diag[f"Q_f{i}"] = Qf[i]
        diag["internal_force"] = np.array([self._internal_force(gm, measurement)])
        return ControlOutput(tau=finite_torques(taus, "MIC"), diagnostics=diag)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
