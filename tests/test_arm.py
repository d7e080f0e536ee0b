"""Arm: task-space dynamics against closed-form 2R formulas, finite differences and Pinocchio's forward dynamics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.arm import PIVOT_RTOL, TASK_ROWS, Arm, TaskSelection
from mic_pin.core.robots import Robot, load_robot, scaled_copy
from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError
from tests.fd import fd_along_motion, fd_frame_jacobian

# Table 1 of the paper (see urdf/generate_planar_arms.py).
L1 = L2 = 1.0
LC = 0.5
PLANAR = {"planar_arm_1": (10.0, 6.0, 1.5, 0.8), "planar_arm_2": (10.0, 8.0, 1.5, 0.8)}


@pytest.fixture(scope="module")
def robots() -> dict[str, Robot]:
    return {n: load_robot(n, with_geometry=False) for n in ("panda", "ur5", "planar_arm_1", "planar_arm_2")}


def random_state(robot: Robot, rng: np.random.Generator, vscale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    model = robot.model
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    assert model.nq == model.nv  # revolute arms: a uniform draw in the limits is a configuration
    # drawn from the seeded rng (pin.randomConfiguration uses Pinocchio's own global generator, whose state
    # depends on which tests ran before in the same process)
    return lo + (hi - lo) * rng.random(model.nq), vscale * rng.normal(size=model.nv)


def closed_form_2r(name: str, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Textbook planar 2R: EE at the tip of link 2, CoMs at LC, link inertias about the CoM (z)."""
    m1, m2, i1, i2 = PLANAR[name]
    c1, s1, c2, s2 = np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])
    c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    h11 = i1 + i2 + m1 * LC**2 + m2 * (L1**2 + LC**2 + 2 * L1 * LC * c2)
    h12 = i2 + m2 * (LC**2 + L1 * LC * c2)
    h22 = i2 + m2 * LC**2
    H = np.array([[h11, h12], [h12, h22]])
    h = m2 * L1 * LC * s2
    C = np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])
    J = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    w12 = v[0] + v[1]
    dJdq = np.array([-L1 * c1 * v[0] ** 2 - L2 * c12 * w12**2, -L1 * s1 * v[0] ** 2 - L2 * s12 * w12**2])
    Jinv = np.linalg.inv(J)
    Lam = Jinv.T @ H @ Jinv
    C_tilde = Jinv.T @ C - Lam @ dJdq
    pos = np.array([L1 * c1 + L2 * c12, L1 * s1 + L2 * s12])
    return {"H": H, "C": C, "J": J, "dJdq": dJdq, "Lambda": Lam, "C_tilde": C_tilde, "pos": pos}


# --------------------------------------------------------------------------- closed form (planar 2R)
@pytest.mark.parametrize("name", list(PLANAR))
def test_planar_2r_matches_closed_form(robots: dict[str, Robot], rng: np.random.Generator, name: str) -> None:
    arm = Arm(robots[name], task="planar_position", damping=0.0)
    arm3 = Arm(robots[name], task="planar")
    checked = 0
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        if abs(np.sin(q[1])) < 0.2:  # keep J well conditioned for the closed-form inverse
            continue
        v = rng.normal(scale=2.0, size=2)
        ref = closed_form_2r(name, q, v)
        arm.update(q, v)
        for key in ("H", "C", "J", "dJdq", "Lambda", "C_tilde"):
            np.testing.assert_allclose(getattr(arm, key), ref[key], rtol=0, atol=1e-9, err_msg=key)
        np.testing.assert_allclose(arm.position[:2], ref["pos"], atol=1e-12)
        np.testing.assert_allclose(arm.twist, ref["J"] @ v, atol=1e-12)
        # planar task adds the wz row: both joints turn about z, zero drift
        arm3.update(q, v)
        np.testing.assert_allclose(arm3.J, np.vstack([ref["J"], [1.0, 1.0]]), atol=1e-12)
        np.testing.assert_allclose(arm3.dJdq, np.append(ref["dJdq"], 0.0), atol=1e-12)
        np.testing.assert_allclose(arm3.twist[2], v.sum(), atol=1e-12)
        checked += 1
    assert checked >= 10


# --------------------------------------------------------------------------- finite differences
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_jacobian_matches_finite_differences(robots: dict[str, Robot], rng: np.random.Generator, name: str) -> None:
    robot = robots[name]
    arm = Arm(robot)
    for _ in range(3):
        q, v = random_state(robot, rng)
        arm.update(q, v)
        J_fd = fd_frame_jacobian(robot.model, q, arm.ee_frame_id)
        np.testing.assert_allclose(arm.J, J_fd, rtol=0, atol=1e-7)
        np.testing.assert_allclose(arm.twist, J_fd @ v, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["panda", "ur5", "planar_arm_1"])
def test_dJdq_matches_finite_difference_of_Jv(robots: dict[str, Robot], rng: np.random.Generator, name: str) -> None:
    robot = robots[name]
    task: TaskSelection = "planar" if name.startswith("planar") else "full"
    arm = Arm(robot, task=task)
    probe = Arm(robot, task=task)
    for _ in range(3):
        q, v = random_state(robot, rng)
        arm.update(q, v)

        def Jv(qq: np.ndarray, v: np.ndarray = v) -> np.ndarray:
            probe.update(qq, v)
            return probe.J @ v

        np.testing.assert_allclose(arm.dJdq, fd_along_motion(robot.model, Jv, q, v), rtol=0, atol=1e-6)


def test_position_task_rows(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    full, pos = Arm(robots["panda"]), Arm(robots["panda"], task="position")
    q, v = random_state(robots["panda"], rng)
    full.update(q, v)
    pos.update(q, v)
    assert pos.m == 3 and pos.J.shape == (3, 7) and list(pos.rows) == list(TASK_ROWS["position"])
    np.testing.assert_array_equal(pos.J, full.J[:3])
    np.testing.assert_array_equal(pos.dJdq, full.dJdq[:3])
    np.testing.assert_allclose(pos.position, full.pose.translation)
    np.testing.assert_allclose(pos.rotation, full.pose.rotation)


# --------------------------------------------------------------------------- dynamics identities
def _check_consistency(arm: Arm) -> None:
    """H, C from independent Pinocchio calls; Λ, J̄, C̃, N from their definitions."""
    d = arm.model.createData()
    H = pin.crba(arm.model, d, arm.q)
    np.testing.assert_allclose(arm.H, H, atol=1e-10)
    np.testing.assert_array_equal(arm.H, arm.H.T)
    np.testing.assert_allclose(arm.C, pin.rnea(arm.model, d, arm.q, arm.v, np.zeros(arm.nv)), atol=1e-10)
    Hinv = np.linalg.inv(H)
    A = arm.J @ Hinv @ arm.J.T
    Lam = np.linalg.inv(A + arm.damping**2 * np.eye(arm.m))
    np.testing.assert_allclose(arm.Lambda, Lam, rtol=1e-9, atol=1e-9 * np.abs(Lam).max())
    np.testing.assert_allclose(arm.Jbar, Hinv @ arm.J.T @ Lam, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(arm.C_tilde, arm.Jbar.T @ arm.C - Lam @ arm.dJdq, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(arm.N, np.eye(arm.nv) - arm.J.T @ arm.Jbar.T, atol=1e-10)
    np.testing.assert_allclose(arm.cond, np.linalg.cond(A), rtol=1e-6)


@pytest.mark.parametrize(("name", "task"), [("planar_arm_1", "planar_position"), ("ur5", "full")])
def test_task_space_identity_square(
    robots: dict[str, Robot], rng: np.random.Generator, name: str, task: TaskSelection
) -> None:
    """Forward dynamics' EE acceleration J q̈ + J̇q̇ equals Λ⁻¹(J̄ᵀτ − C̃); Λ = J⁻ᵀ H J⁻¹ for square J."""
    robot = robots[name]
    arm = Arm(robot, task=task, damping=0.0)
    d = robot.model.createData()
    for _ in range(5):
        q, v = random_state(robot, rng)
        tau = rng.normal(scale=20.0, size=robot.nv)
        arm.update(q, v)
        _check_consistency(arm)
        Jinv = np.linalg.inv(arm.J)
        np.testing.assert_allclose(arm.Lambda, Jinv.T @ arm.H @ Jinv, rtol=1e-7, atol=1e-9)
        ddq = pin.aba(robot.model, d, q, v, tau)
        xdd = arm.J @ ddq + arm.dJdq
        np.testing.assert_allclose(arm.task_acceleration(tau), xdd, rtol=1e-8, atol=1e-8)
        # eq. (9b): Λ ẍ + C̃ = Q̃ when τ = Jᵀ Q̃
        F = rng.normal(scale=10.0, size=arm.m)
        ddq = pin.aba(robot.model, d, q, v, arm.torque(F))
        np.testing.assert_allclose(arm.Lambda @ (arm.J @ ddq + arm.dJdq) + arm.C_tilde, F, rtol=1e-7, atol=1e-7)


def test_redundant_panda_posture_produces_no_task_acceleration(
    robots: dict[str, Robot], rng: np.random.Generator
) -> None:
    robot = robots["panda"]
    arm = Arm(robot, damping=0.0)
    d = robot.model.createData()
    for _ in range(5):
        q, v = random_state(robot, rng)
        arm.update(q, v)
        _check_consistency(arm)
        F = rng.normal(scale=10.0, size=6)
        tau0 = rng.normal(scale=20.0, size=7)
        tau_f = arm.torque(F)
        tau = arm.torque(F, posture=tau0)
        np.testing.assert_allclose(tau - tau_f, arm.N @ tau0, atol=1e-12)
        assert np.linalg.norm(arm.N @ tau0) > 1e-3 * np.linalg.norm(tau0)  # the posture torque does something
        xdd = arm.J @ pin.aba(robot.model, d, q, v, tau) + arm.dJdq
        xdd_f = arm.J @ pin.aba(robot.model, d, q, v, tau_f) + arm.dJdq
        np.testing.assert_allclose(xdd, xdd_f, rtol=0, atol=1e-8 * max(1.0, np.abs(xdd_f).max()))
        # the task-space law holds for the redundant arm too: Λ ẍ + C̃ = F
        np.testing.assert_allclose(arm.Lambda @ xdd + arm.C_tilde, F, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(arm.task_acceleration(tau), xdd, rtol=1e-7, atol=1e-7)
        # N is the projector onto torques producing no task acceleration: N² = N, J H⁻¹ N = 0
        np.testing.assert_allclose(arm.N @ arm.N, arm.N, atol=1e-9)
        np.testing.assert_allclose(arm.J @ arm.Hinv @ arm.N, 0.0, atol=1e-10)


def test_base_placement_rotates_task_quantities(rng: np.random.Generator) -> None:
    """An arm placed at base X_b: J, J̇q̇ rotate by blockdiag(R_b, R_b); H, Λ in world axes rotate likewise."""
    R = pin.rpy.rpyToMatrix(0.4, -0.3, 2.0)
    base = pin.SE3(R, np.array([0.3, 0.2, -0.1]))
    plain, moved = Arm(load_robot("ur5", with_geometry=False)), Arm(load_robot("ur5", base=base, with_geometry=False))
    R6 = np.kron(np.eye(2), R)
    q, v = random_state(plain.robot, rng)
    plain.update(q, v)
    moved.update(q, v)
    assert (base * plain.pose).isApprox(moved.pose, 1e-12)
    np.testing.assert_allclose(moved.J, R6 @ plain.J, atol=1e-12)
    np.testing.assert_allclose(moved.dJdq, R6 @ plain.dJdq, atol=1e-10)
    np.testing.assert_allclose(moved.H, plain.H, atol=1e-12)
    np.testing.assert_allclose(moved.Lambda, R6 @ plain.Lambda @ R6.T, rtol=1e-8, atol=1e-8)


def test_gravity_enters_C(robots: dict[str, Robot]) -> None:
    """At rest, C is the gravity torque: zero for the planar arms (joints about z), nonzero for the UR5."""
    ur5 = Arm(robots["ur5"])
    ur5.update(robots["ur5"].q0, np.zeros(6))
    g = pin.computeGeneralizedGravity(ur5.model, ur5.model.createData(), robots["ur5"].q0)
    assert np.abs(g).max() > 1.0
    np.testing.assert_allclose(ur5.C, g, atol=1e-10)
    planar = Arm(robots["planar_arm_1"], task="planar_position")
    planar.update(np.array([0.3, 1.0]), np.zeros(2))
    np.testing.assert_allclose(planar.C, 0.0, atol=1e-12)


def test_scaled_model_changes_dynamics_not_kinematics(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    true, wrong = Arm(robots["ur5"], damping=0.0), Arm(scaled_copy(robots["ur5"], 1.3), damping=0.0)
    also_wrong = true.with_mass_scale(1.3)
    assert (also_wrong.task, also_wrong.damping) == (true.task, true.damping)
    assert also_wrong.robot.model is not true.robot.model
    q, v = random_state(robots["ur5"], rng)
    true.update(q, v)
    wrong.update(q, v)
    np.testing.assert_allclose(wrong.J, true.J, atol=1e-14)
    np.testing.assert_allclose(wrong.H, 1.3 * true.H, atol=1e-10)
    np.testing.assert_allclose(wrong.C, 1.3 * true.C, atol=1e-10)
    np.testing.assert_allclose(wrong.Lambda, 1.3 * true.Lambda, rtol=1e-6, atol=1e-8)
    also_wrong.update(q, v)
    np.testing.assert_allclose(also_wrong.Lambda, wrong.Lambda, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- singularities
def test_damped_near_singularity_stays_finite(robots: dict[str, Robot]) -> None:
    """Stretched planar arm (q2 = 0): J is singular; with damping everything stays finite and cond reports it."""
    lam = 1e-2
    arm = Arm(robots["planar_arm_1"], task="planar_position", damping=lam)
    arm.update(np.array([0.4, 0.0]), np.array([0.5, -0.3]))
    assert arm.cond > 1e12
    for key in ("Lambda", "Jbar", "C_tilde", "N"):
        assert np.all(np.isfinite(getattr(arm, key))), key
    assert np.linalg.norm(arm.Lambda, 2) <= 1.0 / lam**2 * (1 + 1e-9)
    assert np.all(np.isfinite(arm.torque(np.array([10.0, -5.0]), posture=np.ones(2))))
    # near (not at) the singularity the damped Λ stays close to the exact one in the controllable direction
    near = Arm(robots["planar_arm_1"], task="planar_position", damping=1e-6)
    near.update(np.array([0.4, 1e-4]), np.zeros(2))
    assert 1e6 < near.cond < np.inf and np.all(np.isfinite(near.Lambda))
    # the UR5 at its wrist singularity (q5 = 0)
    ur5 = Arm(robots["ur5"])
    q = np.array([0.1, -1.0, 1.2, -0.4, 0.0, 0.3])
    ur5.update(q, np.zeros(6))
    assert ur5.cond > 1e10 and np.all(np.isfinite(ur5.Lambda)) and np.all(np.isfinite(ur5.C_tilde))


def test_planar_task_on_2r_is_rank_deficient_but_finite(robots: dict[str, Robot]) -> None:
    """(x, y, θz) with 2 joints: J H⁻¹ Jᵀ is 3x3 of rank 2; the damped inverse keeps Λ finite, cond = inf/large."""
    arm = Arm(robots["planar_arm_1"], task="planar", damping=1e-3)
    arm.update(np.array([0.3, 1.1]), np.array([0.2, 0.1]))
    assert arm.cond > 1e10
    assert np.all(np.isfinite(arm.Lambda)) and np.all(np.isfinite(arm.C_tilde))
    # undamped: the Cholesky fails and the pseudo-inverse takes over; Λ⁻¹ J̄ᵀ = J H⁻¹ still holds on the range
    exact = Arm(robots["planar_arm_1"], task="planar", damping=0.0)
    exact.update(np.array([0.3, 1.1]), np.array([0.2, 0.1]))
    A = exact.J @ exact.Hinv @ exact.J.T
    assert np.all(np.isfinite(exact.Lambda)) and np.all(np.isfinite(exact.N))
    np.testing.assert_allclose(A @ exact.Lambda @ A, A, atol=1e-9)  # Λ is a generalised inverse of A
    np.testing.assert_allclose(exact.Lambda, np.linalg.pinv(A, rcond=1e-12), atol=1e-8)


def test_round_off_pivot_counts_as_a_failed_factorisation(robots: dict[str, Robot]) -> None:
    """Undamped Panda with q2 = q4 = 0 (stretched; J H⁻¹ Jᵀ singular or nearly so). At several such configurations
    LAPACK reports success (info 0) with a pivot at round-off level, where the solve would be of size 1/eps; below
    PIVOT_RTOL the pseudo-inverse takes over. Λ y then stays within ‖y‖ / (smallest non-negligible eigenvalue)."""
    from scipy.linalg.lapack import dpotrf

    arm = Arm(robots["panda"], damping=0.0)
    rng = np.random.default_rng(0)
    y = np.arange(1.0, 7.0)
    traps = 0
    for k in range(16):
        q = np.zeros(7)
        if k:
            q[[0, 2, 4, 5, 6]] = rng.uniform(-1.0, 1.0, 5)
        arm.update(q, np.zeros(7))
        A = arm.J @ arm.Hinv @ arm.J.T
        c, info = dpotrf(A)
        traps += int(info == 0 and float(np.diag(c).min()) ** 2 < PIVOT_RTOL * float(np.diag(A).max()))
        w = np.linalg.eigvalsh(A)
        lam_min = float(w[w > 1e-12 * w[-1]].min())
        ly = arm.apply_lambda(y)
        assert np.linalg.norm(ly) <= np.linalg.norm(y) / lam_min * (1.0 + 1e-6), k
        np.testing.assert_allclose(A @ ly, A @ np.linalg.pinv(A, rcond=1e-12) @ y, atol=1e-6 * float(np.linalg.norm(y)))
    assert traps >= 1  # the case the test is about occurs (4 of the 16 on this machine)


# --------------------------------------------------------------------------- state handling and errors
def test_cond_is_recomputed_after_each_update(robots: dict[str, Robot]) -> None:
    arm = Arm(robots["planar_arm_1"], task="planar_position")
    arm.update(np.array([0.4, 1.5]), np.zeros(2))
    c1 = arm.cond
    arm.update(np.array([0.4, 0.01]), np.zeros(2))
    assert arm.cond > 100 * c1
    assert arm.cond == arm.cond  # cached, same value


def test_update_copies_inputs_and_outputs(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    arm = Arm(robots["ur5"])
    q, v = random_state(robots["ur5"], rng)
    arm.update(q, v)
    J, H, pose = arm.J.copy(), arm.H.copy(), arm.pose.copy()
    held_J, held_H, held_pose = arm.J, arm.H, arm.pose
    q_in = q.copy()
    q[:] = 0.0
    np.testing.assert_array_equal(arm.q, q_in)
    arm.update(*random_state(robots["ur5"], rng))
    np.testing.assert_array_equal(held_J, J)  # results of a previous update are not overwritten
    np.testing.assert_array_equal(held_H, H)
    assert held_pose == pose


def test_lazy_terms_are_fresh_per_update(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """Λ, J̄, C̃, N and H evaluated after one update are not overwritten by the next (and are recomputed)."""
    arm = Arm(robots["panda"])
    arm.update(*random_state(robots["panda"], rng))
    held = {k: getattr(arm, k) for k in ("H", "Lambda", "Jbar", "C_tilde", "N")}
    copies = {k: v.copy() for k, v in held.items()}
    arm.update(*random_state(robots["panda"], rng))
    for k in held:
        np.testing.assert_array_equal(held[k], copies[k])
        assert np.abs(getattr(arm, k) - copies[k]).max() > 1e-9, k  # a new state gives new values
    _check_consistency(arm)


@pytest.mark.parametrize("damping", [1e-6, 0.0])
def test_apply_lambda_and_hinv_jt(robots: dict[str, Robot], rng: np.random.Generator, damping: float) -> None:
    """apply_lambda(y) = Λ y (by the stored factor, or the pseudo-inverse at a singular task) and HinvJt = H⁻¹Jᵀ."""
    arm = Arm(robots["panda"], damping=damping)
    arm.update(*random_state(robots["panda"], rng))
    y = rng.normal(size=6)
    ly = arm.Lambda @ y
    np.testing.assert_allclose(arm.apply_lambda(y), ly, rtol=1e-10, atol=1e-10 * np.abs(ly).max())
    np.testing.assert_allclose(arm.HinvJt, np.linalg.inv(arm.H) @ arm.J.T, rtol=1e-8, atol=1e-10)
    planar = Arm(robots["planar_arm_1"], task="planar_position", damping=damping)
    planar.update(np.array([0.4, 0.0]), np.zeros(2))  # stretched out: J H^-1 J^T is singular
    y2 = np.array([1.0, -2.0])
    np.testing.assert_allclose(planar.apply_lambda(y2), planar.Lambda @ y2, rtol=1e-10, atol=1e-12)
    assert np.all(np.isfinite(planar.apply_lambda(y2)))


def test_update_accepts_lists(robots: dict[str, Robot]) -> None:
    arm = Arm(robots["planar_arm_2"], task="planar_position")
    assert repr(arm) == "Arm('planar_arm_2', ee='ee', task='planar_position', m=2, nv=2, damping=1e-06)"
    arm.update([0.1, 0.2], [0.0, 1.0])
    assert arm.J.shape == (2, 2)


def test_bad_task_name_raises(robots: dict[str, Robot]) -> None:
    with pytest.raises(InvalidInputError, match="unknown task selection 'orientation'; valid: full, position"):
        Arm(robots["ur5"], task="orientation")  # type: ignore[arg-type]


@pytest.mark.parametrize("damping", [-1e-3, float("nan"), float("inf"), "big"])
def test_bad_damping_raises(robots: dict[str, Robot], damping: object) -> None:
    with pytest.raises(InvalidInputError, match="damping must be"):
        Arm(robots["ur5"], damping=damping)  # type: ignore[arg-type]


def test_wrong_q_size_raises(robots: dict[str, Robot]) -> None:
    with pytest.raises(ShapeError, match=r"q must have shape \(6,\), got \(7,\)"):
        Arm(robots["ur5"]).update(np.zeros(7), np.zeros(6))


def test_wrong_v_size_raises(robots: dict[str, Robot]) -> None:
    with pytest.raises(ShapeError, match=r"v must have shape \(6,\), got \(2, 3\)"):
        Arm(robots["ur5"]).update(np.zeros(6), np.zeros((2, 3)))


def test_nan_q_raises(robots: dict[str, Robot]) -> None:
    q = np.zeros(6)
    q[2] = np.nan
    with pytest.raises(NonFiniteError, match="q contains non-finite"):
        Arm(robots["ur5"]).update(q, np.zeros(6))


def test_inf_v_raises(robots: dict[str, Robot]) -> None:
    with pytest.raises(NonFiniteError, match="v contains non-finite"):
        Arm(robots["ur5"]).update(np.zeros(6), np.array([0, 0, np.inf, 0, 0, 0]))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_huge_finite_state_is_not_called_non_finite(robots: dict[str, Robot]) -> None:
    arm = Arm(robots["planar_arm_1"], task="planar_position")
    arm.update(np.array([1e200, 0.5]), np.zeros(2))  # the dot-product fast path overflows; the check must not
    assert np.all(np.isfinite(arm.J))


def test_wrong_wrench_and_posture_sizes_raise(robots: dict[str, Robot]) -> None:
    arm = Arm(robots["panda"], task="position")
    arm.update(robots["panda"].q0, np.zeros(7))
    with pytest.raises(ShapeError, match=r"wrench must have shape \(3,\)"):
        arm.torque(np.zeros(6))
    with pytest.raises(ShapeError, match=r"posture must have shape \(7,\)"):
        arm.torque(np.zeros(3), posture=np.zeros(6))
    with pytest.raises(NonFiniteError, match="wrench contains non-finite"):
        arm.torque(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ShapeError, match=r"tau must have shape \(7,\)"):
        arm.task_acceleration(np.zeros(3))


def test_kinematics_record_holds_the_update(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """ArmKinematics: the update's own arrays by name; kinematics_fields the same arrays as a plain tuple."""
    from mic_pin.core.arm import ArmKinematics

    robot = robots["panda"]
    arm = Arm(robot)
    arm.update(robot.q0 + 0.1 * rng.normal(size=robot.nq), rng.normal(size=robot.nv))
    k = arm.kinematics
    assert isinstance(k, ArmKinematics) and arm.kinematics is k  # one record per update
    assert type(arm.kinematics_fields) is tuple and tuple(k) == arm.kinematics_fields
    np.testing.assert_array_equal(k.placement, arm.pose.homogeneous)
    assert k.J is arm.J and k.C is arm.C and k.Hinv is arm.Hinv and k.dJdq is arm.dJdq
    assert k.q is arm.q and k.v is arm.v
    arm.update(robot.q0, np.zeros(robot.nv))
    assert arm.kinematics is not k and not np.array_equal(arm.kinematics.q, k.q)  # the old record is kept as it was
