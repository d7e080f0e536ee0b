"""Inverse kinematics of one arm with joint limits as constraints, on pink (differential IK as a QP per step).

:func:`solve_arm_ik` places an arm's end-effector (TCP) frame on a target: the whole frame (``"pose"``), its origin
(``"position"``), or in a planar scene (x, y, θ_z) (``"planar_pose"``) or (x, y) (``"planar_position"``). Each step
is pink's differential IK,

.. math::

    \\min_{\\Delta q} \\tfrac12 \\| J \\Delta q + e \\|^2 + \\tfrac{\\mu}{2} \\| \\Delta q \\|^2
    \\quad \\text{s.t.} \\quad \\gamma (q_{min} \\ominus q) \\le \\Delta q \\le \\gamma (q_{max} \\ominus q)

(pink's :class:`~pink.limits.ConfigurationLimit`, gain :math:`\\gamma`: the joint limits are constraints, never a
clamp afterwards), solved by a dense QP solver through qpsolvers. The error :math:`e` is ``-log6`` of the EE-to-target
placement in the EE frame with the EE frame's ``LOCAL`` Jacobian (pose rows; :math:`J_{log6} \\approx I` near the
target) or the world position difference with the ``LOCAL_WORLD_ALIGNED`` one (position rows). With no limit active
the step is the classical damped least squares :math:`\\Delta q = -J^T (J J^T + \\mu I)^{-1} e`, capped in norm.

Around it: a conservative reachability check first (the target farther from the first joint than the sum of the
chain's link lengths cannot be reached: no iteration is spent), then an attempt from the guess and seeded random
restarts within the joint limits until one converges with no joint at a limit. The result reports the residual,
the joints at a limit (a converged solution may touch one: it is reported, never hidden) and the attempts made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from mic_pin.core.robots import Robot, wrap_into_limits
from mic_pin.exceptions import InvalidInputError, SolverError

__all__ = ["IK_TASKS", "ArmIKResult", "IKSettings", "IKTask", "chain_reach", "joints_at_limits", "solve_arm_ik"]

IKTask = Literal["pose", "position", "planar_pose", "planar_position"]
IK_TASKS: tuple[str, ...] = ("pose", "position", "planar_pose", "planar_position")

#: Rows of the 6-D error kept by each IK task (pose rows: the EE frame's log6; position rows: world axes).
_ROWS: dict[str, tuple[int, ...]] = {
    "pose": (0, 1, 2, 3, 4, 5),
    "position": (0, 1, 2),
    "planar_pose": (0, 1, 5),
    "planar_position": (0, 1),
}

#: QP solvers tried in this order (dense, accurate ones first; OSQP's default tolerances are too loose here).
_SOLVERS = ("daqp", "quadprog", "proxqp", "clarabel", "osqp")


@dataclass(frozen=True)
class IKSettings:
    """How :func:`solve_arm_ik` iterates.

    Attributes:
        tol: Residual norm to reach [m, rad] (pose rows mix both).
        max_iter: Iteration cap per attempt.
        restarts: Random restarts after the attempt from the guess (0: the guess only).
        seed: Seed of the restarts' generator (the same seed, the same restarts).
        limit_tol: A joint within this distance [rad or m] of a limit counts as at the limit.
        limit_gain: pink's configuration-limit gain in (0, 1]: the share of the distance to a limit a step may use.
        damping: Tikhonov weight of the step (pink's ``damping``).
        max_step: Largest step norm [rad] (a step beyond it is scaled down: stays inside the limits).
        solver: qpsolvers backend name; None: the first installed of daqp, quadprog, proxqp, clarabel, osqp.
    """

    tol: float = 1e-10
    max_iter: int = 300
    restarts: int = 30
    seed: int = 0
    limit_tol: float = 1e-4
    limit_gain: float = 1.0
    damping: float = 1e-8
    max_step: float = 0.5
    solver: str | None = None

    def __post_init__(self) -> None:
        for name in ("tol", "limit_tol", "max_step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"IKSettings.{name} must be a finite number > 0, got {v!r}", name=name, value=v)
        if not (0.0 < self.limit_gain <= 1.0):
            raise InvalidInputError(
                f"IKSettings.limit_gain must be in (0, 1], got {self.limit_gain!r}",
                name="limit_gain",
                value=self.limit_gain,
            )
        for name in ("max_iter", "restarts"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < (1 if name == "max_iter" else 0):
                raise InvalidInputError(
                    f"IKSettings.{name} must be an integer >= 0 (max_iter >= 1), got {v!r}", name=name, value=v
                )
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise InvalidInputError(
                f"IKSettings.damping must be finite and >= 0, got {self.damping!r}", name="damping", value=self.damping
            )


class ArmIKResult(NamedTuple):
    """One arm's IK outcome.

    Attributes:
        q: The best configuration found [rad] (nq,): within the joint limits.
        residual: Its task error norm [m, rad].
        converged: ``residual <= tol``.
        at_limits: Names of the joints within ``limit_tol`` of a limit at ``q`` (empty when none).
        attempts: Attempts made (1 = the guess only).
        reachable: False when the reachability check found the target beyond the chain's reach (no attempt made).
        reach: The chain's reach [m] from its first joint (inf when it has a prismatic joint).
        distance: The target's distance [m] from the first joint.
    """

    q: np.ndarray
    residual: float
    converged: bool
    at_limits: tuple[str, ...]
    attempts: int
    reachable: bool
    reach: float
    distance: float


def _solver(settings: IKSettings) -> str:
    import qpsolvers

    if settings.solver is not None:
        if settings.solver not in qpsolvers.available_solvers:
            raise SolverError(
                f"QP solver {settings.solver!r} is not installed; installed: {', '.join(qpsolvers.available_solvers)}"
            )
        return settings.solver
    for s in _SOLVERS:
        if s in qpsolvers.available_solvers:
            return s
    raise SolverError(f"no QP solver for the IK among {', '.join(_SOLVERS)}: pip install daqp")  # pragma: no cover


def chain_reach(robot: Robot) -> tuple[float, np.ndarray]:
    """An upper bound of the distance [m] the EE origin can get from the first joint, and that joint's origin.

    For revolute chains, the distance between consecutive joint origins is fixed (the norm of each joint's
    placement offset), so the sum of those and of the EE frame's offset bounds the reach. ``inf`` when the chain has
    a prismatic (or other non-revolute) joint. The first joint's origin does not move (world frame [m]).
    """
    model = robot.model
    fid = robot.ee_frame_id
    j = int(model.frames[fid].parentJoint)
    reach = float(np.linalg.norm(model.frames[fid].placement.translation))
    chain = []
    while j > 0:
        chain.append(j)
        j = int(model.parents[j])
    chain.reverse()
    if not chain:
        return 0.0, np.asarray(model.frames[fid].placement.translation, dtype=float)
    for k in chain:
        name = model.joints[k].shortname()
        if "Prismatic" in name or name.endswith(("PX", "PY", "PZ")) or "Free" in name or "Planar" in name:
            return math.inf, np.asarray(model.jointPlacements[chain[0]].translation, dtype=float)
    for k in chain[1:]:
        reach += float(np.linalg.norm(model.jointPlacements[k].translation))
    # the first joint's origin in the world: its placement in the universe (the base is folded in)
    origin = np.asarray(model.jointPlacements[chain[0]].translation, dtype=float)
    return reach, origin


def joints_at_limits(robot: Robot, q: np.ndarray, tol: float = 1e-4) -> tuple[str, ...]:
    """Names of the 1-DOF joints of ``robot`` within ``tol`` [rad or m] of a finite position limit at ``q``."""
    model = robot.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    out = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1:
            continue
        i = jm.idx_q
        if (np.isfinite(lo[i]) and q[i] - lo[i] <= tol) or (np.isfinite(hi[i]) and hi[i] - q[i] <= tol):
            if hi[i] > lo[i]:
                out.append(str(model.names[j]))
    return tuple(out)


def _random_configuration(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    """A configuration drawn uniformly within the joint limits (infinite ones read as +-pi; continuous: any angle)."""
    lo = np.maximum(np.asarray(model.lowerPositionLimit, dtype=float), -np.pi)
    hi = np.minimum(np.asarray(model.upperPositionLimit, dtype=float), np.pi)
    v = np.zeros(model.nv)
    q = np.asarray(pin.neutral(model), dtype=float).copy()
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1 and jm.nv == 1:
            i = jm.idx_q
            q[i] = lo[i] + (hi[i] - lo[i]) * rng.random() if hi[i] > lo[i] else q[i]
        elif jm.nq == 2 and jm.nv == 1:  # continuous (cos, sin)
            v[jm.idx_v] = rng.uniform(-np.pi, np.pi)
    return np.asarray(pin.integrate(model, q, v))


def _inside(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """``q`` wrapped by whole turns into the limits where possible, then clipped to them (an IK start only)."""
    q = wrap_into_limits(model, q)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 1:
            i = jm.idx_q
            if np.isfinite(lo[i]) and np.isfinite(hi[i]) and hi[i] > lo[i]:
                q[i] = min(max(q[i], lo[i]), hi[i])
    return q


def _make_task(model: pin.Model, fid: int, target: pin.SE3, rows: tuple[int, ...]):  # type: ignore[no-untyped-def]
    """A pink task: the selected rows of the EE's error to ``target`` and of the EE frame's Jacobian."""
    from pink.tasks import Task

    sel = list(rows)
    pose = len(rows) == 6 or 5 in rows

    class _RowsTask(Task):
        def compute_error(self, configuration):  # type: ignore[no-untyped-def]
            oMe = configuration.data.oMf[fid]
            if pose:
                return -pin.log6(oMe.actInv(target)).vector[sel]
            return (oMe.translation - target.translation)[sel]

        def compute_jacobian(self, configuration):  # type: ignore[no-untyped-def]
            frame = pin.ReferenceFrame.LOCAL if pose else pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            return pin.getFrameJacobian(model, configuration.data, fid, frame)[sel]

        def __repr__(self) -> str:
            return f"_RowsTask(rows={sel})"

    return _RowsTask(cost=1.0, gain=1.0, lm_damping=0.0)


def _attempt(
    model: pin.Model,
    fid: int,
    target: pin.SE3,
    rows: tuple[int, ...],
    q0: np.ndarray,
    settings: IKSettings,
    solver: str,
) -> tuple[np.ndarray, float]:
    """One damped-Newton run of pink's differential IK from ``q0``; returns (q, residual)."""
    import pink
    from pink.exceptions import PinkError
    from pink.limits import ConfigurationLimit

    cfg = pink.Configuration(model, model.createData(), _inside(model, q0))
    task = _make_task(model, fid, target, rows)
    limits = [ConfigurationLimit(model, config_limit_gain=settings.limit_gain)]
    best_q, best = cfg.q.copy(), math.inf
    stall = 0
    for _ in range(settings.max_iter):
        res = float(np.linalg.norm(task.compute_error(cfg)))
        if res < best:
            stall = 0 if res < 0.99 * best else stall + 1
            best, best_q = res, cfg.q.copy()
        else:
            stall += 1
        if best <= settings.tol or stall >= 25:
            break
        try:
            dq = pink.solve_ik(
                cfg, [task], dt=1.0, solver=solver, damping=settings.damping, limits=limits, safety_break=False
            )
        except PinkError:
            break
        n = float(np.linalg.norm(dq))
        if not math.isfinite(n):
            break
        if n > settings.max_step:
            dq = dq * (settings.max_step / n)  # the feasible set is a box around 0: a shorter step stays feasible
        cfg.integrate_inplace(dq, 1.0)
    return np.asarray(best_q, dtype=float).copy(), best


def solve_arm_ik(
    robot: Robot,
    target: pin.SE3,
    task: IKTask | str = "pose",
    q_guess: np.ndarray | None = None,
    settings: IKSettings | None = None,
) -> ArmIKResult:
    """Joint configuration placing ``robot``'s EE frame on ``target`` within the joint limits.

    Attempts: from ``q_guess`` (default ``robot.q0``; moved inside the limits first), then ``settings.restarts``
    seeded random configurations within the limits, until one converges with no joint at a limit. The result is
    the first such solution, else the converged one touching the fewest limits, else the smallest residual.

    Args:
        robot: The arm (its base folded into the model: ``target`` is in the world frame).
        target: Where the EE frame must be (world frame).
        task: ``"pose"`` (6 rows), ``"position"`` (3), ``"planar_pose"`` (x, y, θ_z), ``"planar_position"`` (x, y).
        q_guess: Starting configuration [rad] (nq,).
        settings: Iteration settings (:class:`IKSettings`).

    Returns:
        An :class:`ArmIKResult` (check ``converged`` and ``at_limits``).

    Raises:
        InvalidInputError: unknown ``task``, a target that is not an SE3.
        ShapeError: a guess of the wrong size.
        SolverError: the requested QP solver is not installed.
    """
    from mic_pin.validation import as_vector

    if task not in _ROWS:
        raise InvalidInputError(f"unknown IK task {task!r}; valid: {', '.join(IK_TASKS)}", name="task", value=task)
    if not isinstance(target, pin.SE3):
        raise InvalidInputError("target must be a pinocchio.SE3", name="target", value=target)
    st = settings or IKSettings()
    solver = _solver(st)
    model = pin.Model(robot.model)  # pink annotates the model it works on: keep the robot's own untouched
    fid = robot.ee_frame_id
    rows = _ROWS[task]
    q0 = robot.q0 if q_guess is None else as_vector(q_guess, robot.nq, "q_guess")
    reach, origin = chain_reach(robot)
    planar = task.startswith("planar")
    d_vec = target.translation - origin
    distance = float(np.linalg.norm(d_vec[:2] if planar else d_vec))
    if distance > reach + 1e-9:
        q_in = _inside(model, np.asarray(q0, dtype=float))
        return ArmIKResult(q_in, distance - reach, False, (), 0, False, reach, distance)
    rng = np.random.default_rng(st.seed)
    best: tuple[int, float, np.ndarray, tuple[str, ...]] | None = None  # (n at limits, residual, q, names)
    fallback: tuple[float, np.ndarray] | None = None
    attempts = 0
    for k in range(st.restarts + 1):
        start = np.asarray(q0, dtype=float) if k == 0 else _random_configuration(model, rng)
        q, res = _attempt(model, fid, target, rows, start, st, solver)
        attempts += 1
        if res <= st.tol:
            names = joints_at_limits(robot, q, st.limit_tol)
            if best is None or len(names) < best[0]:
                best = (len(names), res, q, names)
            if not names:
                break
        elif fallback is None or res < fallback[0]:
            fallback = (res, q)
    if best is not None:
        return ArmIKResult(best[2], best[1], True, best[3], attempts, True, reach, distance)
    assert fallback is not None
    res, q = fallback
    return ArmIKResult(q, res, False, joints_at_limits(robot, q, st.limit_tol), attempts, True, reach, distance)
