"""controllers.mic_kernel with Euler (roll-pitch-yaw) object coordinates against MIC's Python path (the reference).

The compiled tick takes the object model's own coordinate maps (:meth:`mic_pin.core.payload.ObjectModel.update`,
``error``) and evaluates the law in the kernel; every combination of object task (``full``, ``planar``), grasp kind
(rigid, pivot, compliant), arm task and contact term the Python path allows with Euler coordinates is compared tick
by tick (``RTOL`` of ``tests/test_mic_kernel.py``, relative to each array's magnitude) and in closed loop, and the
singular attitude (pitch +-pi/2) raises SingularityError on both paths.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from controllers import OIC
from mic_pin.core.arm import Arm, TaskSelection
from mic_pin.core.estimation import VelocityDifferenceEstimator
from mic_pin.core.grasp import GraspKind
from mic_pin.core.trajectory import ExponentialApproach
from mic_pin.exceptions import SingularityError
from tests.run_compare import assert_runs_agree
from tests.test_mic_kernel import (
    GAINS,
    PAYLOAD,
    Scenario,
    _assert_same,
    _run_pair,
    _Subclass,
    wall_push_runs,
)
from tests.test_mic_kernel_layouts import COUPLED

EULER: dict[str, Any] = {"coordinates": "euler"}


@pytest.fixture(autouse=True)
def _jit_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MIC_PIN_JIT", raising=False)


_LAYOUTS: dict[str, tuple[list[str], list[TaskSelection], list[GraspKind], bool]] = {
    "two_pandas": (["panda", "panda"], ["full", "full"], ["rigid", "rigid"], False),
    "ur5_panda": (["ur5", "panda"], ["full", "full"], ["rigid", "rigid"], False),
    "pivots": (["panda"] * 3, ["full", "position", "position"], ["rigid", "pivot", "pivot"], False),
    "compliant": (["panda", "panda"], ["full", "position"], ["compliant", "compliant"], False),
    "planar_pandas": (["panda", "panda"], ["planar", "planar_position"], ["rigid", "pivot"], True),
    "planar_compliant": (["panda", "panda"], ["planar_position", "planar_position"], ["compliant", "compliant"], True),
}


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("term", ["rigid_image", "object"])
@pytest.mark.parametrize("layout", list(_LAYOUTS))
def test_euler_tick_matches_python(layout: str, term: str, seed: int) -> None:
    """Every object task and grasp kind, both contact terms, coupled gains, random states: compiled == Python."""
    kinds, tasks, grasp_kinds, planar = _LAYOUTS[layout]
    sc = Scenario(
        kinds, seed=300 + 17 * seed + len(layout), ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=planar
    )
    gains = COUPLED.restrict(np.array([0, 1, 5])) if planar else COUPLED
    fast, _, _ = _run_pair(sc, 3, gains=gains, ee_contact_term=term, **EULER)
    assert fast.kernel_layout.euler and fast.object_model.coordinates == "euler"


def test_euler_planar_task_with_a_tilted_object_matches_python() -> None:
    """A planar Euler task while the measured object is tilted out of its plane (S not block-diagonal)."""
    kinds, tasks, grasp_kinds, _ = _LAYOUTS["planar_pandas"]
    sc = Scenario(kinds, seed=214, ticks=3, grasp_kinds=grasp_kinds, tasks=tasks, planar=True)
    tilt = pin.exp3(np.array([0.2, -0.15, 0.0]))
    sc.steps = [
        (t, q, v, pin.SE3(tilt @ pose.rotation, pose.translation), tw, wr) for t, q, v, pose, tw, wr in sc.steps
    ]
    _run_pair(sc, 3, **EULER)


@pytest.mark.parametrize("estimator", ["desired", "commanded", "velocity_difference", "pose_difference"])
def test_euler_tick_matches_python_estimators(estimator: str) -> None:
    """(A.5) on each estimator's history in Euler coordinates (their xdd_des, x_dot and pose increments)."""
    sc = Scenario(["panda", "panda"], seed=41, ticks=4)
    _run_pair(sc, 4, estimator=estimator, **EULER)


def test_euler_tick_matches_python_filtered() -> None:
    """The low-passed estimate (the library's default estimator) in Euler coordinates."""
    sc = Scenario(["panda", "panda"], seed=42, ticks=4)
    _run_pair(sc, 4, estimator=VelocityDifferenceEstimator(filter_time_constant=0.005), **EULER)


def two_phase_case(kw: dict[str, Any], planar: bool, seed: int) -> tuple[Scenario, dict[str, Any]]:
    """A two-Panda scenario for a two-phase tick (full or planar object task) and its controller arguments ``kw``
    (a constant F_int resized to the planar grasps' 3 components each)."""
    if not planar:
        return Scenario(["panda", "panda"], seed=seed, ticks=3), kw
    sc = Scenario(["panda", "panda"], seed=seed, ticks=3, tasks=["planar", "planar"], planar=True)
    return sc, ({"internal_force": np.linspace(-1.0, 1.0, 6)} if "internal_force" in kw else kw)


TWO_PHASE = pytest.mark.parametrize(
    "kw",
    [{"internal_force_solver": _Subclass()}, {"internal_force": np.linspace(-3.0, 3.0, 12)}],
    ids=["solver_subclass", "constant_internal_force"],
)


@TWO_PHASE
@pytest.mark.parametrize("planar", [False, True], ids=["full", "planar"])
def test_euler_two_phase_tick_matches_python(kw: dict[str, Any], planar: bool) -> None:
    """The two compiled halves with the solver between them: the solver gets the generalised wrench and G with S."""
    sc, kw = two_phase_case(kw, planar, seed=43)
    fast, _, _ = _run_pair(sc, 3, **kw, **EULER)
    assert fast.kernel_layout.two_phase


@pytest.mark.parametrize("where", ["measured", "reference"])
@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "python"])
def test_singular_attitude_raises_on_both_paths(where: str, jit: bool) -> None:
    """Pitch = pi/2 (measured or in the reference) raises SingularityError, and the next tick is unaffected."""
    sc = Scenario(["panda", "panda"], seed=44, ticks=2)
    singular = pin.rpy.rpyToMatrix(0.3, np.pi / 2, -0.2)
    if where == "reference":
        pose = pin.SE3(singular, sc.obj0.translation)
        sc.trajectory = ExponentialApproach(pose, pose, 0.5)
    ctl = sc.controller(jit, **EULER)
    assert ctl.backend == ("numba" if jit else "python"), ctl.backend_reason
    m = sc.meas(0)
    if where == "measured":
        m.object_pose = pin.SE3(singular, m.object_pose.translation)
    with pytest.raises(SingularityError):
        ctl.compute(m)
    if where == "measured":  # a rejected tick leaves no trace: the next one equals a fresh controller's
        twin = sc.controller(jit, **EULER)
        _assert_same(ctl.compute(sc.meas(1)), twin.compute(sc.meas(1)))


def test_kernel_support_covers_euler_for_mic_and_oic() -> None:
    """MIC and OIC take the compiled tick with Euler coordinates (OIC's: tests/test_oic_kernel_euler.py)."""
    sc = Scenario(["panda", "panda"], seed=45)
    assert sc.controller(True, **EULER).backend == "numba"
    arms = [Arm(r) for r in sc.robots]
    oic = OIC(arms, PAYLOAD, sc.grasps, sc.trajectory, GAINS, coordinates="euler", jit=True)
    assert (oic.backend, oic.backend_reason) == ("numba", None)
    assert oic.kernel_layout.euler


@pytest.mark.parametrize("term", ["rigid_image", "object"])
def test_euler_closed_loop_runs_agree(term: str) -> None:
    """Two Pandas push the box into a wall for 0.3 s in Euler coordinates, compiled vs Python: every recorded series
    agrees to 1e-10 relative to its magnitude (tests/test_mic_kernel.py's closed-loop tolerance)."""

    def goal(x0: pin.SE3) -> pin.SE3:
        return pin.SE3(x0.rotation @ pin.exp3(np.array([0.0, 0.1, 0.2])), x0.translation + np.array([0.1, 0.0, 0.0]))

    a, b = wall_push_runs(goal, 0.25, 0.3, 0.005, strict=True, ee_contact_term=term, **EULER)
    assert np.abs(b["contact_force"][:, 0]).max() > 10.0  # it does hit the wall
    assert_runs_agree(a, b, 1e-10)


# ---------------------------------------------------------------------------------------------------------------
def _rotations(seed: int, count: int) -> list[np.ndarray]:
    """Random rotations, plus the axis-aligned and near-singular ones (pitch at and around +-pi/2, yaw at +-pi)."""
    rng = np.random.default_rng(seed)
    out = [pin.exp3(rng.normal(size=3) * s) for s in (0.1, 1.0, 3.0) for _ in range(count)]
    for r, p, y in [(0, 0, 0), (0.3, np.pi / 2, 0.2), (-1.0, -np.pi / 2, 2.0), (0.1, 1.5707, -3.0), (2.0, -0.4, np.pi)]:
        out.append(pin.rpy.rpyToMatrix(r, p, y))
    out += [pin.utils.rotate("x", np.pi), pin.utils.rotate("y", np.pi), pin.utils.rotate("z", -np.pi)]
    return out


def test_matrix_to_rpy_matches_pinocchio() -> None:
    """The port of ``pin.rpy.matrixToRpy`` (Eigen's eulerAngles(2, 1, 0) and Pinocchio's fold) to round-off."""
    from controllers.kernel_blocks import matrix_to_rpy

    for R in _rotations(0, 200):
        ref = pin.rpy.matrixToRpy(R)
        got = np.array(matrix_to_rpy(np.ascontiguousarray(R)))
        np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-14)


def test_rpy_jacobians_match_pinocchio() -> None:
    """S, S^-1 and S_dot (world frame) against ``pin.rpy``, to round-off."""
    from controllers.kernel_blocks import rpy_jacobian, rpy_jacobian_inverse, rpy_jacobian_time_derivative

    rng = np.random.default_rng(1)
    out = np.empty(11)
    for _ in range(200):
        rpy = rng.uniform(-np.pi, np.pi, size=3)
        rpy[1] = rng.uniform(-1.5, 1.5)
        rpy_dot = rng.normal(size=3)
        rpy_jacobian(rpy[1], rpy[2], out, 2)
        np.testing.assert_allclose(out[2:].reshape(3, 3), pin.rpy.computeRpyJacobian(rpy, pin.WORLD), atol=1e-15)
        rpy_jacobian_inverse(rpy[1], rpy[2], out, 1)
        inv = pin.rpy.computeRpyJacobianInverse(rpy, pin.WORLD)
        np.testing.assert_allclose(out[1:10].reshape(3, 3), inv, rtol=1e-15, atol=1e-15)
        rpy_jacobian_time_derivative(rpy[1], rpy[2], rpy_dot[1], rpy_dot[2], out, 0)
        dS = pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_dot, pin.WORLD)
        np.testing.assert_allclose(out[:9].reshape(3, 3), dS, rtol=0.0, atol=1e-15)


def test_wrap_angle_is_numpys_mod() -> None:
    """The angle error's wrap, ``np.mod(d + pi, 2 pi) - pi``, bit for bit."""
    from controllers.mic_kernel import _wrap_angle

    rng = np.random.default_rng(2)
    ds = np.concatenate([rng.uniform(-7.0, 7.0, 500), [0.0, -0.0, np.pi, -np.pi, 2 * np.pi, -3 * np.pi, 1e-17]])
    for d in ds:
        assert _wrap_angle(float(d)) == float(np.mod(d + np.pi, 2.0 * np.pi) - np.pi), d


def test_pitch_tolerance_written_out_agrees() -> None:
    """The kernel's singular-pitch tolerance is the object model's."""
    from controllers.mic_kernel import EULER_PITCH_TOL
    from mic_pin.core import payload

    assert EULER_PITCH_TOL == payload._EULER_PITCH_TOL


def test_compiled_object_state_is_the_models() -> None:
    """After a compiled Euler tick the object model holds what ``update`` computes (rpy, S, S_dot, x_dot, M, F)."""
    sc = Scenario(["panda", "panda"], seed=46, ticks=2)
    fast = sc.controller(True, **EULER)
    ref = sc.controller(False, **EULER)
    for k in range(2):
        fast.compute(sc.meas(k))
        ref.compute(sc.meas(k))
        for attr in ("rpy", "rpy_dot", "S", "S_dot", "xdot", "M", "F_omega", "inertia_world"):
            x, y = np.asarray(getattr(fast.object_model, attr)), np.asarray(getattr(ref.object_model, attr))
            np.testing.assert_allclose(x, y, rtol=0.0, atol=1e-12 * max(float(np.abs(y).max()), 1e-9), err_msg=attr)
