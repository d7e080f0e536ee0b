"""Scores of a recorded task run: derived series (:class:`TaskSeries`) and metrics (:class:`TaskMetrics`).

The metrics (units in brackets):

- object position error ``||p_ref - p||`` [m] (RMS over the run, RMS before the first contact, final) and
  orientation error ``||log3(R_ref R^T)||`` [rad];
- EE position error of each arm against its reference from the grasp constraints (25) [m] (worst arm);
- contact force: peak norm [N], steady normal force (mean over the last ``steady_window`` seconds) [N] and the
  impedance's prediction for it (:meth:`mic_pin.scenarios.CooperativeTask.predicted_steady_force`);
- internal force: the null-space part (1 - G#G) F_e of the measured wrist wrenches, moved to the grasp points and
  written in grasp components; its force rows' norm [N] (two arms squeezing with ±s along their grasp axis give
  sqrt(2) s) and moment rows' norm [N m];
- stability: the run completed, the object came to rest (speed below ``rest_speed``), the contact force settled
  over the steady window (the mean normal force of its two halves differ by less than 5 % or 1 N: a drift fails)
  and the run does not chatter (:class:`ChatterThresholds`): once a contact was made, it is lost at most
  ``max_contact_losses`` times in the whole run (the impact's bounces) and never in the steady window, the contact
  is present during at least ``min_contact_fraction`` of the steady window, and the normal force's peak-to-peak over
  that window is at most ``max_spread_ratio`` times the predicted steady force (at least ``min_spread`` [N]). A
  steady window without any contact counts as a chatter when a contact was made before (a bounce-off); a run that
  never touches passes these tests. The contact force scored is the plant's (sensor noise does not enter it); a ripple
  within ``min_spread`` or the spread ratio passes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.events import RunEvent
from mic_pin.core.grasp import Grasp
from mic_pin.core.grasp_matrix import GraspMap
from mic_pin.core.trajectory import ee_offset, sample_poses
from mic_pin.core.wrenches import shift_wrench
from mic_pin.sim.simulator import WARM_START_SETTLED_RTOL

if TYPE_CHECKING:
    from mic_pin.core.payload import ObjectTask
    from mic_pin.core.robots import Robot
    from mic_pin.scenarios.task import CooperativeTask
    from mic_pin.sim import SimResult

__all__ = [
    "WARM_START_RTOL",
    "ChatterThresholds",
    "ChatterVerdict",
    "TaskMetrics",
    "TaskSeries",
    "chatter_verdict",
    "ee_positions",
    "evaluate_run",
    "internal_force_series",
    "task_series",
    "warm_start_event",
]


@dataclass(frozen=True)
class ChatterThresholds:
    """What counts as a chatter in :func:`evaluate_run` (a run passes when every test passes).

    Attributes:
        max_contact_losses: Largest number of contact losses after the first contact over the whole run. An
            impact on a stiff, lightly damped wall bounces tens of times before it settles (``mic-pin stiffness``
            records the counts); a chatter loses the contact every few control periods, hundreds of times.
        min_contact_fraction: Smallest fraction of the steady window with the contact present (force norm > 1 N).
        max_spread_ratio: Largest peak-to-peak normal force over the steady window, relative to the predicted
            steady force (or, without a prediction, to the steady window's mean normal force).
        min_spread: A spread below this [N] always passes (sensor-level ripple against a small force).
    """

    max_contact_losses: int = 100
    min_contact_fraction: float = 0.99
    max_spread_ratio: float = 0.1
    min_spread: float = 1.0


@dataclass(frozen=True)
class TaskMetrics:
    """Scores of one run (see the module docstring for the definitions).

    Attributes:
        completed: The simulation reached its end (no divergence / constraint violation).
        stable: Completed, at rest at the end, contact force settled and no chatter.
        error: The simulation error's message when not completed.
        object_error_rms: RMS object position error over the run [m].
        object_error_rms_free: RMS object position error before the first contact [m] (whole run without one).
        object_error_final: Object position error at the end [m].
        object_rotation_error_rms: RMS object orientation error [rad].
        object_rotation_error_final: [rad].
        ee_error_rms: Largest over the arms of the RMS EE position error [m].
        ee_error_rms_free: The same before the first contact [m].
        ee_error_final: Largest EE position error at the end [m].
        t_contact: First time the contact force exceeds 1 N [s], or None.
        contact_force_peak: Largest contact force norm [N].
        contact_force_steady: Mean normal contact force over the steady window [N].
        contact_force_predicted: The impedance's prediction of it [N] (None when undefined).
        contact_force_spread: Peak-to-peak normal force over the steady window [N].
        internal_force_rms: RMS of the internal force (force rows) over the run [N].
        internal_force_peak: [N].
        internal_force_steady: Mean over the steady window [N].
        internal_moment_peak: Largest internal moment (moment rows) [N m].
        final_speed: Object CoM speed at the end [m/s].
        contact_losses: Times the contact was lost (after the first contact).
        contact_losses_steady: Times it was lost within the steady window.
        contact_fraction_steady: Fraction of the steady window with the contact present (nan without a window).
        contact_spread_ratio: ``contact_force_spread`` over the predicted steady force (or over the steady mean
            without a prediction; nan when neither is positive).
        warm_start_converged: The warm start's fixed-point iteration converged (None: no warm start); see
            :func:`warm_start_event`.
        chatter: The run failed a test of :class:`ChatterThresholds`.
        chatter_reasons: Which tests failed (``"contact_losses"``, ``"steady_contact_losses"``,
            ``"contact_fraction"``, ``"force_spread"``), empty when none.
        torque_saturated: Any commanded joint torque beyond the actuator limit.
        wall_time: Simulation wall time [s].
    """

    completed: bool
    stable: bool
    error: str | None
    object_error_rms: float
    object_error_rms_free: float
    object_error_final: float
    object_rotation_error_rms: float
    object_rotation_error_final: float
    ee_error_rms: float
    ee_error_rms_free: float
    ee_error_final: float
    t_contact: float | None
    contact_force_peak: float
    contact_force_steady: float
    contact_force_predicted: float | None
    contact_force_spread: float
    internal_force_rms: float
    internal_force_peak: float
    internal_force_steady: float
    internal_moment_peak: float
    final_speed: float
    contact_losses: int
    torque_saturated: bool
    wall_time: float
    contact_losses_steady: int = 0
    contact_fraction_steady: float = math.nan
    contact_spread_ratio: float = math.nan
    chatter: bool = False
    chatter_reasons: tuple[str, ...] = ()
    warm_start_converged: bool | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable and flat (floats, bools, None, strings: ``chatter_reasons`` comma-separated)."""
        d = asdict(self)
        d["chatter_reasons"] = ",".join(self.chatter_reasons)
        return d


@dataclass(frozen=True)
class TaskSeries:
    """Derived time series of one run (time along axis 0).

    Attributes:
        t: Time [s], (T,).
        object_error: Object position error p_ref - p [m], (T, 3).
        object_rotation_error: log3(R_ref R^T) [rad], (T, 3).
        ee_error: Per arm, EE position error norm [m], (T, n).
        contact_normal: Normal contact force on the object (along the wall's outward normal) [N], (T,).
        internal_force: Norm of the internal force rows [N], (T,).
        internal_moment: Norm of the internal moment rows [N m], (T,).
    """

    t: np.ndarray
    object_error: np.ndarray
    object_rotation_error: np.ndarray
    ee_error: np.ndarray
    contact_normal: np.ndarray
    internal_force: np.ndarray
    internal_moment: np.ndarray


def task_series(
    task: CooperativeTask, result: SimResult, *, references: tuple[np.ndarray, np.ndarray] | None = None
) -> TaskSeries:
    """The derived series of a recorded run (see :class:`TaskSeries`).

    ``references``: the object reference's positions (T, 3) and rotations (T, 3, 3) at the run's ticks
    (:func:`mic_pin.core.trajectory.sample_poses`), if already sampled.
    """
    t = np.asarray(result["t"], dtype=float)
    T = t.shape[0]
    pos = np.asarray(result["object_position"], dtype=float)
    quat = np.asarray(result["object_quaternion"], dtype=float)
    rots = _rotation_array(quat)
    p_ref, R_ref = sample_poses(task.trajectory, t) if references is None else references
    R_ref = np.asarray(R_ref, dtype=float)
    e_obj = p_ref - pos if T else np.zeros((0, 3))
    e_rot = _log3_array(np.matmul(R_ref, rots.transpose(0, 2, 1))) if T else np.zeros((0, 3))
    n = task.n_arms
    ee_pos = ee_positions(result, task.scene.robots)
    ee = np.zeros((T, n))
    for i, g in enumerate(task.scene.grasps):
        # the EE reference's position (grasp constraint (25), :func:`mic_pin.core.trajectory.ee_reference`)
        # (R_ref r for every tick, as one product of the stacked rows: np.matmul(R_ref, r)'s products, one call)
        p_ee = p_ref + (R_ref.reshape(-1, 3) @ ee_offset(g).translation).reshape(-1, 3) if T else np.zeros((0, 3))
        ee[:, i] = np.linalg.norm(p_ee - ee_pos[i], axis=1)
    wall = task.wall
    cf = np.asarray(result["contact_force"], dtype=float)
    fn = cf[:, :3] @ wall.normal if wall is not None else np.linalg.norm(cf[:, :3], axis=1)
    planar = task.gains.dim == 3  # a planar task (CooperativeTask): the grasp map's planar rows
    f_int, n_int = internal_force_series(
        task.scene.grasps, result, ee_pos, task="planar" if planar else "full", rotations=rots
    )
    return TaskSeries(
        t=t,
        object_error=e_obj,
        object_rotation_error=e_rot,
        ee_error=ee,
        contact_normal=fn,
        internal_force=f_int,
        internal_moment=n_int,
    )


def ee_positions(result: SimResult, robots: Sequence[Robot]) -> list[np.ndarray]:
    """Per arm, the EE frame origin [m] in the world at every recorded tick (forward kinematics of ``q{i}``).

    Pinocchio's ``forwardKinematics`` and ``updateFramePlacement`` at every tick, the EE origin read through a
    view of ``data.oMf`` (when Pinocchio gives one: else from each returned placement).
    """
    fk, place = pin.forwardKinematics, pin.updateFramePlacement  # (looked up once: called at every tick)
    out = []
    for i, robot in enumerate(robots):
        model, data, ee = robot.model, robot.model.createData(), robot.ee_frame_id
        q = np.asarray(result[f"q{i}"], dtype=float)
        pts = np.zeros((q.shape[0], 3))
        if q.shape[0]:
            view = _placement_view(data, ee)
            before = np.array(view)
            fk(model, data, q[0])
            first = place(model, data, ee).translation
            pts[0] = first
            if np.array_equal(view, first) and not np.array_equal(before, first):  # the view follows the data
                for qk, row in zip(q[1:], pts[1:]):
                    fk(model, data, qk)
                    place(model, data, ee)
                    row[...] = view
            else:
                for qk, row in zip(q[1:], pts[1:]):
                    fk(model, data, qk)
                    row[...] = place(model, data, ee).translation
        out.append(pts)
    return out


def _placement_view(data: pin.Data, frame: int) -> np.ndarray:
    """``data.oMf[frame].translation``: a view of the data's frame origin [m] (no new array per tick)."""
    return np.asarray(data.oMf[frame].translation)


def internal_force_series(
    grasps: Sequence[Grasp],
    result: SimResult,
    ee_pos: Sequence[np.ndarray],
    task: ObjectTask = "full",
    *,
    rotations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Norms of the force and moment rows of (1 - G#G) F_e for the measured wrist wrenches, per tick.

    Each measured wrench (on the object, at EE i's origin, world-aligned) is moved to its grasp point at the
    measured object pose and written in that grasp's components; G is built from the true grasps (unit weights).
    Evaluated for all ticks at once (the steps of :meth:`mic_pin.core.grasp_matrix.GraspMatrix.project` on stacked
    arrays) when the grasp map has its object-frame factor (unit weights: always, unless rank deficient), else
    tick by tick.

    Args:
        grasps: The grasps (true placements).
        result: The recorded run (``t``, ``object_position``, ``object_quaternion``, ``wrist_wrench{i}``).
        ee_pos: Per arm, its EE origin [m] at every tick (:func:`ee_positions`).
        task: The object task of the grasp map (``"planar"``: x, y, theta_z rows).
        rotations: The object's rotation matrices (T, 3, 3) from ``object_quaternion`` (normalised), if already
            computed.

    Returns:
        (internal force [N], internal moment [N m]), each (T,).
    """
    t = np.asarray(result["t"])
    T = t.shape[0]
    gmap = GraspMap(list(grasps), task=task)
    pos = np.asarray(result["object_position"], dtype=float).reshape(T, 3)
    rots = _rotation_array(np.asarray(result["object_quaternion"], dtype=float)) if rotations is None else rotations
    n = len(grasps)
    wr = np.stack([np.asarray(result[f"wrist_wrench{i}"], dtype=float).reshape(T, 6) for i in range(n)], axis=1)
    ee = np.stack([np.asarray(p, dtype=float).reshape(T, 3) for p in ee_pos[:n]], axis=1)
    lin_mask = np.concatenate([np.arange(sl.stop - sl.start) < 3 for sl in gmap.slices])
    if T == 0:
        return np.zeros(0), np.zeros(0)
    if gmap.object_frame.pinv is not None:
        f_int = _project_batch(gmap, rots, pos, wr, ee)
    else:  # no object-frame factor (rank-deficient grasps): the grasp map tick by tick
        f_int = np.zeros((T, gmap.k))
        for k in range(T):
            gm = gmap.update(pin.SE3(rots[k], pos[k]))
            comps = []
            for i in range(n):
                w_g = shift_wrench(wr[k, i], ee[k, i], pos[k] + gm.levers[i])  # from the EE to the grasp point
                comps.append(gm.bases[i].T @ w_g)
            f_int[k] = gm.project(np.concatenate(comps))
    return np.linalg.norm(f_int[:, lin_mask], axis=1), np.linalg.norm(f_int[:, ~lin_mask], axis=1)


def _project_batch(gmap: GraspMap, R: np.ndarray, pos: np.ndarray, wr: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """(1 - G#G) F_e at every tick (T, k): the fast path of ``GraspMatrix.project`` on stacked arrays.

    ``R`` (T, 3, 3) object rotations, ``pos`` (T, 3) CoM positions, ``wr`` (T, n, 6) wrenches at the EE origins
    ``ee`` (T, n, 3), world-aligned; the grasp map has its object-frame factor (``object_frame.pinv``).
    """
    T, n = wr.shape[0], wr.shape[1]
    of = gmap.object_frame
    assert of.pinv is not None
    Rt = R.transpose(0, 2, 1)
    # (T, n, 3): r_i = R p_i, and (T, n, 3, 3): R R_body_i, each as one product of the stacked rows of R (the same
    # products as tick by tick, in fewer calls)
    R_rows = R.reshape(3 * T, 3)
    levers = np.ascontiguousarray(np.matmul(R_rows, of.points.T).reshape(T, 3, n).transpose(0, 2, 1))
    grot = np.empty((T, n, 3, 3))
    for i in range(n):
        grot[:, i] = np.matmul(R_rows, of.rotations[i]).reshape(T, 3, 3)
    # the measured wrenches moved from the EE origins to the grasp points
    w_g = wr.copy()
    w_g[..., 3:] += np.cross(ee - (pos[:, None, :] + levers), wr[..., :3])
    # in each grasp's components: R_i^T (f, n), the transmitted ones
    F = np.matmul(w_g.reshape(T, n, 2, 3), grot).reshape(T, 6 * n)[:, gmap.flat_index]
    # G F: from the components back to world wrenches at the grasp points, summed at the CoM
    loc = np.zeros((T, 6 * n))
    loc[:, gmap.flat_index] = F
    W = np.matmul(grot, loc.reshape(T, n, 2, 3).transpose(0, 1, 3, 2)).transpose(0, 1, 3, 2).reshape(T, n, 6)
    f = W[..., :3]
    tot = np.empty((T, 6))
    tot[:, :3] = f.sum(axis=1)
    A = np.matmul(levers.transpose(0, 2, 1), f)  # sum_i r_i f_i^T: its antisymmetric part is sum_i r_i x f_i
    tot[:, 3:] = W[..., 3:].sum(axis=1)
    tot[:, 3] += A[:, 1, 2] - A[:, 2, 1]
    tot[:, 4] += A[:, 2, 0] - A[:, 0, 2]
    tot[:, 5] += A[:, 0, 1] - A[:, 1, 0]
    # G# (G F) in the object frame, back to world wrenches, then to components
    if gmap.m == 6:
        wb = np.matmul(tot.reshape(T, 2, 3), R).reshape(T, 6)
    else:  # the task rows only (G F's other rows are not part of it)
        w6 = np.zeros((T, 6))
        w6[:, gmap.rows] = tot[:, gmap.rows]
        wb = np.matmul(w6.reshape(T, 2, 3), R).reshape(T, 6)[:, gmap.rows]
    out_b = wb @ of.pinv.T  # (T, 6n)
    out = np.matmul(out_b.reshape(T, 2 * n, 3), Rt)  # world wrenches at the grasp points, (T, 2n, 3)
    back = np.matmul(out, R).reshape(T, 6 * n) @ of.components.T  # to_components
    return np.asarray(F - back)


def _rotation_array(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) of recorded quaternions (x, y, z, w) ((T, 4)), normalised first.

    ``pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()`` for all the ticks at once: Eigen's operations in
    Eigen's order (the squared norm summed as (x^2 + z^2) + (y^2 + w^2), then the matrix from twice the products),
    equal to it to round-off.
    """
    q = np.asarray(quat, dtype=float).reshape(-1, 4)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    n2 = (x * x + z * z) + (y * y + w * w)
    n = np.sqrt(n2)
    unit = n2 > 0.0  # (Eigen leaves a zero quaternion as it is)
    d = np.where(unit, n, 1.0)
    x, y, z, w = x / d, y / d, z / d, w / d
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1.0 - (tyy + tzz)
    R[:, 0, 1] = txy - twz
    R[:, 0, 2] = txz + twy
    R[:, 1, 0] = txy + twz
    R[:, 1, 1] = 1.0 - (txx + tzz)
    R[:, 1, 2] = tyz - twx
    R[:, 2, 0] = txz - twy
    R[:, 2, 1] = tyz + twx
    R[:, 2, 2] = 1.0 - (txx + tyy)
    return R


_EPS = float(np.finfo(float).eps)
_PREC2 = _EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion precision<2>


def _norm3(v: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of ``v`` (T, 3), summed as Eigen sums a 3-vector's squares ((a + b) + c)."""
    return np.sqrt((v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) + v[:, 2] * v[:, 2])


def _theta_axis(i0: int, val: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's ``internal::compute_theta_axis<i0>`` for every tick: (angle (T,), unit axis (T, 3))."""
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    s = np.sqrt(val + _EPS + _EPS * _EPS) * np.where(R[:, i2, i1] >= R[:, i1, i2], 1.0, -1.0)
    axis = np.empty((R.shape[0], 3))
    axis[:, i0] = s / 2.0
    inv = 1.0 / (2.0 * s)
    axis[:, i1] = inv * (R[:, i1, i0] + R[:, i0, i1])
    axis[:, i2] = inv * (R[:, i2, i0] + R[:, i0, i2])
    w = inv * (R[:, i2, i1] - R[:, i1, i2])
    norm = _norm3(axis)
    return 2.0 * np.arctan2(norm, w), axis / norm[:, None]


def _log3_array(R: np.ndarray) -> np.ndarray:
    """``pin.log3`` of every rotation of ``R`` (T, 3, 3): the rotation vectors (T, 3) [rad].

    Pinocchio's ``log3_impl`` on stacked arrays, its operations in its order: the columns renormalised, the
    nominal angle (acos, or its expansions next to 0 and pi) with theta / sin(theta) times the antisymmetric part,
    and, for the rotations next to pi only, the axis of the largest diagonal-based estimate. Equal to ``pin.log3``
    to round-off (its conditioning near pi included).
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # (the branches not taken)
        c0 = R[:, :, 0] / _norm3(R[:, :, 0])[:, None]
        c1 = R[:, :, 1] / _norm3(R[:, :, 1])[:, None]
        c2 = np.cross(c0, c1)
        c0 = np.cross(c1, c2)
        Rn = np.stack([c0, c1, c2], axis=2)
        tr = Rn[:, 0, 0] + (Rn[:, 1, 1] + Rn[:, 2, 2])  # (Eigen's unrolled sum of a 3-vector)
        cos_value = (tr - 1.0) / 2.0
        acos_expansion = np.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
        theta_nominal = np.where(
            tr <= 3.0 - _PREC2,
            np.where(tr >= -1.0 + _PREC2, np.arccos(cos_value), math.pi - acos_expansion),
            acos_expansion,
        )
        out = np.empty((R.shape[0], 3))
        out[:, 0] = 0.5 * (Rn[:, 2, 1] - Rn[:, 1, 2])  # the antisymmetric part
        out[:, 1] = 0.5 * (Rn[:, 0, 2] - Rn[:, 2, 0])
        out[:, 2] = 0.5 * (Rn[:, 1, 0] - Rn[:, 0, 1])
        a2 = (out[:, 0] * out[:, 0] + out[:, 1] * out[:, 1]) + out[:, 2] * out[:, 2]
        t = np.where(
            theta_nominal >= _PREC2, theta_nominal / np.sin(theta_nominal), 1.0 + a2 / 6.0 + a2 * a2 * 3.0 / 40.0
        )
        out *= t[:, None]
        near_pi = np.flatnonzero(~(cos_value >= -1.0 + _PREC2))  # the singular branch (Pinocchio's else)
        if near_pi.size:
            Rs, trs = Rn[near_pi], tr[near_pi]
            v = [2.0 * Rs[:, j, j] - trs + 1.0 for j in range(3)]
            (th0, ax0), (th1, ax1), (th2, ax2) = (_theta_axis(j, v[j], Rs) for j in range(3))
            ge01, ge02, ge12 = v[0] >= v[1], v[0] >= v[2], v[1] >= v[2]
            theta = np.where(ge01, np.where(ge02, th0, th2), np.where(ge12, th1, th2))
            ge01, ge02, ge12 = ge01[:, None], ge02[:, None], ge12[:, None]
            axis = np.where(ge01, np.where(ge02, ax0, ax2), np.where(ge12, ax1, ax2))
            out[near_pi] = theta[:, None] * axis
        return out


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if x.size else math.nan


def _final(x: np.ndarray) -> float:
    return float(x[-1]) if x.size else math.nan


def _peak(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else math.nan


class ChatterVerdict(NamedTuple):
    """The chatter tests of one run (:func:`chatter_verdict`).

    Attributes:
        losses: Contact losses after the first contact (whole run).
        losses_steady: Contact losses within the steady window.
        fraction: Fraction of the steady window with the contact present (nan without a window).
        spread_ratio: Peak-to-peak normal force over the steady window relative to the reference force.
        reasons: The failed tests (empty: no chatter).
    """

    losses: int
    losses_steady: int
    fraction: float
    spread_ratio: float
    reasons: tuple[str, ...]


def _losses(touching: np.ndarray) -> int:
    return int(np.sum(touching[:-1] & ~touching[1:])) if touching.size > 1 else 0


def chatter_verdict(
    touching: np.ndarray,
    steady: np.ndarray,
    normal_force: np.ndarray,
    predicted: float | None,
    thresholds: ChatterThresholds | None = None,
) -> ChatterVerdict:
    """The chatter tests of :class:`ChatterThresholds` on a run's contact series.

    Args:
        touching: Per tick, the contact is present (force norm > 1 N), (T,) bool.
        steady: Per tick, inside the steady window, (T,) bool.
        normal_force: Normal contact force on the object [N], (T,).
        predicted: The predicted steady force [N] (None or <= 0: the steady window's mean is the reference).
        thresholds: The limits (default :class:`ChatterThresholds`).

    Returns:
        The counts, fraction, spread ratio and failed tests. A run that never touches passes every test.
    """
    th = thresholds or ChatterThresholds()
    hit = np.flatnonzero(touching)
    fn = normal_force[steady]
    if hit.size == 0:
        return ChatterVerdict(0, 0, math.nan if fn.size == 0 else 0.0, 0.0, ())
    losses = _losses(touching[hit[0] :])
    in_steady = touching[steady]
    losses_steady = _losses(in_steady)
    fraction = float(np.mean(in_steady)) if in_steady.size else math.nan
    spread = float(np.ptp(fn)) if fn.size else 0.0
    ref = float(predicted) if predicted is not None and predicted > 0.0 else abs(_mean(fn))
    ratio = spread / ref if ref > 0.0 else (math.inf if spread > th.min_spread else 0.0)
    reasons = []
    if losses > th.max_contact_losses:
        reasons.append("contact_losses")
    if losses_steady > 0:
        reasons.append("steady_contact_losses")
    if not fraction >= th.min_contact_fraction:  # nan (no window) fails too
        reasons.append("contact_fraction")
    if spread > th.min_spread and ratio > th.max_spread_ratio:
        reasons.append("force_spread")
    return ChatterVerdict(losses, losses_steady, fraction, ratio, tuple(reasons))


#: The simulator's warm start stops after this many iterations (:meth:`mic_pin.sim.Simulator.run`).
_WARM_START_MAX_ITER = 100


#: A warm start counts as converged when its last change is below this fraction of the start torque's norm (the
#: plant's own rule, :data:`mic_pin.sim.simulator.WARM_START_SETTLED_RTOL`).
WARM_START_RTOL = WARM_START_SETTLED_RTOL


def warm_start_event(result: SimResult) -> RunEvent | None:
    """The run's ``warm_start_not_converged`` event, or None when the warm start converged (or there was none).

    Read from the run only: an event of that kind in ``result.events`` (the plant may record one) or, without it,
    ``result.metadata["simulation"]["warm_start"]`` (``{"iterations", "last_change"}``, or ``"settled"`` when
    the plant states it): the iteration stopped at its cap with a last change [N m] above :data:`WARM_START_RTOL`
    times the norm of the start torque (all arms' first ``tau_cmd``, at least 1 N m), the plant's own rule.
    """
    for e in result.events:
        if e.kind == "warm_start_not_converged":
            return e
    ws = (result.metadata.get("simulation") or {}).get("warm_start")
    if not ws:
        return None
    it, change = int(ws.get("iterations", 0)), float(ws.get("last_change", 0.0))
    converged = ws.get("settled")
    if converged is None:
        tau0 = [np.asarray(v, dtype=float)[0] for k, v in result.series.items() if k.startswith("tau_cmd") and len(v)]
        scale = max(1.0, float(np.linalg.norm(np.concatenate(tau0)))) if tau0 else 1.0
        converged = it < _WARM_START_MAX_ITER or change <= WARM_START_RTOL * scale
    if converged:
        return None
    return RunEvent(
        0.0,
        "warm_start_not_converged",
        f"the warm start stopped after {it} iterations with the torque still changing by {change:.3g} N m: the "
        "run starts from a torque that is not the controller's own (a phantom transient at t = 0)",
        value=change,
    )


def evaluate_run(
    task: CooperativeTask,
    result: SimResult,
    series: TaskSeries | None = None,
    *,
    error: str | None = None,
    predicted: float | None = None,
    steady_window: float = 0.3,
    rest_speed: float = 5e-3,
    wall_time: float = math.nan,
    chatter: ChatterThresholds | None = None,
) -> TaskMetrics:
    """Score a recorded run (see :class:`TaskMetrics`; ``chatter``: the limits of the chatter tests).

    ``result`` may come from any plant (mic-pin's, MuJoCo, a robot's log) if it holds these series (T ticks, the
    names of :class:`mic_pin.sim.SimResult`; ``result[name]`` must return an array):

    - ``t`` (T,) [s]; ``object_position`` (T, 3) [m], the CoM in the world; ``object_quaternion`` (T, 4), the
      object orientation as (x, y, z, w) (Pinocchio's order, not MuJoCo's);
    - ``object_twist`` (T, 6) (v_G, ω) [m/s, rad/s], world-aligned at the CoM (only its last row's speed is read);
    - ``contact_force`` (T, 6) the environment's wrench on the object (f, n) [N, N m], world-aligned at the CoM;
    - per arm i: ``q{i}`` (T, nq_i) [rad] (the EE positions by forward kinematics of ``task.scene.robots``),
      ``wrist_wrench{i}`` (T, 6) the wrench the EE applies on the object, world-aligned at the EE origin [N, N m],
      ``tau_cmd{i}`` (T, nv_i) the commanded torques [N m];
    - ``result.metadata["completed"]`` (optional, default True); ``result.metadata["simulation"]["warm_start"]``
      (optional: the plant's warm-start record, ``{"iterations", "last_change", "converged", "settled"}``; without
      it ``warm_start_converged`` is None).

    A missing series raises :class:`~mic_pin.exceptions.UnknownNameError` (from ``SimResult``).
    """
    s = series if series is not None else task_series(task, result)
    t = s.t
    completed = error is None and bool(result.metadata.get("completed", True))
    e = np.linalg.norm(s.object_error, axis=1)
    er = np.linalg.norm(s.object_rotation_error, axis=1)
    cf = np.asarray(result["contact_force"], dtype=float)
    fnorm = np.linalg.norm(cf[:, :3], axis=1)
    touching = fnorm > 1.0
    k_c = int(np.argmax(touching)) if touching.any() else None
    free = slice(0, k_c if k_c is not None else len(t))
    steady = t >= t[-1] - steady_window if len(t) else np.zeros(0, dtype=bool)
    fn_steady = s.contact_normal[steady]
    verdict = chatter_verdict(touching, steady, s.contact_normal, predicted, chatter)
    speed = float(np.linalg.norm(np.asarray(result["object_twist"])[-1, :3])) if len(t) else math.nan
    mean_fn = _mean(fn_steady)
    spread = float(np.ptp(fn_steady)) if fn_steady.size else math.nan
    settled = False
    if fn_steady.size >= 2:
        half = fn_steady.size // 2
        drift = abs(float(np.mean(fn_steady[half:])) - float(np.mean(fn_steady[:half])))
        settled = drift <= max(1.0, 0.05 * abs(mean_fn))
    sat = False
    for i in range(task.n_arms):
        lim = task.scene.torque_limits(i)
        sat = sat or bool(np.any(np.abs(np.asarray(result[f"tau_cmd{i}"])) > lim))
    ee_free = s.ee_error[free]
    return TaskMetrics(
        completed=completed,
        stable=bool(completed and speed < rest_speed and settled and not verdict.reasons),
        error=error,
        object_error_rms=_rms(e),
        object_error_rms_free=_rms(e[free]),
        object_error_final=_final(e),
        object_rotation_error_rms=_rms(er),
        object_rotation_error_final=_final(er),
        ee_error_rms=float(max(_rms(s.ee_error[:, i]) for i in range(task.n_arms))),
        ee_error_rms_free=float(max(_rms(ee_free[:, i]) for i in range(task.n_arms))),
        ee_error_final=float(np.max(s.ee_error[-1])) if len(t) else math.nan,
        t_contact=None if k_c is None else float(t[k_c]),
        contact_force_peak=float(np.max(fnorm)) if fnorm.size else 0.0,
        contact_force_steady=mean_fn,
        contact_force_predicted=predicted,
        contact_force_spread=spread,
        internal_force_rms=_rms(s.internal_force),
        internal_force_peak=_peak(s.internal_force),
        internal_force_steady=_mean(s.internal_force[steady]),
        internal_moment_peak=_peak(s.internal_moment),
        final_speed=speed,
        contact_losses=verdict.losses,
        torque_saturated=sat,
        wall_time=float(wall_time),
        contact_losses_steady=verdict.losses_steady,
        contact_fraction_steady=verdict.fraction,
        contact_spread_ratio=verdict.spread_ratio,
        chatter=bool(verdict.reasons),
        chatter_reasons=verdict.reasons,
        warm_start_converged=None
        if not (result.metadata.get("simulation") or {}).get("warm_start")
        else warm_start_event(result) is None,
    )
