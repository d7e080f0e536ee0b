"""Object references and grasp constraints (25): values, finite-difference derivatives, grasp constraint."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mic_pin.core.grasp import Grasp
from mic_pin.core.trajectory import (
    ExponentialApproach,
    Hold,
    PointToPoint,
    Reference,
    Trajectory,
    TrajectorySequence,
    ee_offset,
    ee_reference,
    is_kernel_ready,
    planar_pose,
    sample_poses,
    sampler_into,
    sampler_many,
)
from mic_pin.exceptions import InvalidInputError, NotPositiveError

START = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.4, -0.1, 0.3]))
GOAL = pin.SE3(pin.rpy.rpyToMatrix(-0.4, 0.5, 1.2), np.array([0.6, 0.2, 0.5]))


def _check_derivatives(traj: Trajectory, times: np.ndarray, h: float = 1e-5, tol: float = 1e-6) -> None:
    for t in times:
        a, b, c = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
        np.testing.assert_allclose((c.position - a.position) / (2 * h), b.twist[:3], atol=tol)
        np.testing.assert_allclose(pin.log3(c.rotation @ a.rotation.T) / (2 * h), b.twist[3:], atol=tol)
        np.testing.assert_allclose((c.twist - a.twist) / (2 * h), b.acceleration, atol=tol * 10)


def test_exponential_approach_is_the_papers_formula() -> None:
    tr = ExponentialApproach(planar_pose(0.0, 0.5, 0.0), planar_pose(1.0, 0.5, 0.0), tau=1.0)
    for t in (0.0, 0.5, 2.0, 7.0):
        np.testing.assert_allclose(tr.sample(t).position, [1 - np.exp(-t), 0.5, 0.0], atol=1e-15)
    _check_derivatives(ExponentialApproach(START, GOAL, tau=0.7, t0=0.2), np.array([0.3, 1.0, 3.0]))


def test_point_to_point_boundaries_and_derivatives() -> None:
    tr = PointToPoint(START, GOAL, duration=2.0, t0=0.5)
    s0, s1 = tr.sample(0.5), tr.sample(2.5)
    np.testing.assert_allclose(s0.position, START.translation)
    np.testing.assert_allclose(s1.position, GOAL.translation, atol=1e-14)
    np.testing.assert_allclose(s1.rotation, GOAL.rotation, atol=1e-12)
    for s in (s0, s1, tr.sample(-1.0), tr.sample(9.0)):
        np.testing.assert_allclose(s.twist, 0.0, atol=1e-14)
        np.testing.assert_allclose(s.acceleration, 0.0, atol=1e-14)
    _check_derivatives(tr, np.array([0.7, 1.5, 2.2]))


def test_sequence_switches_segments() -> None:
    mid = pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.0]))
    seq = TrajectorySequence([PointToPoint(START, mid, 1.0), Hold(mid), PointToPoint(mid, GOAL, 1.0)], [1.0, 0.5])
    np.testing.assert_allclose(seq.sample(1.2).position, mid.translation)
    np.testing.assert_allclose(seq.sample(5.0).position, GOAL.translation, atol=1e-14)
    _check_derivatives(seq, np.array([0.3, 1.7, 2.1]))


def test_ee_references_satisfy_the_grasp_constraint_with_derivatives(rng: np.random.Generator) -> None:
    traj = ExponentialApproach(START, GOAL, tau=0.5)
    grasps = [
        Grasp(0, pin.SE3(pin.exp3(rng.normal(size=3)), np.array([0.0, -0.2, 0.05])), kind="rigid"),
        Grasp(1, pin.SE3(np.eye(3), np.array([0.0, 0.2, 0.0])), kind="pivot"),
        Grasp(
            2,
            pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])),
            kind="compliant",
            stiffness=np.full(3, 1e4),
            free_length=np.array([0.0, 0.0, 0.05]),
        ),
    ]
    for g in grasps:

        def ee(t: float, g: Grasp = g) -> Reference:
            return ee_reference(traj.sample(t), g)

        class _T:
            def sample(self, t: float) -> Reference:
                return ee(t)

        for t in (0.1, 0.6, 1.5):
            ref_o, ref_e = traj.sample(t), ee(t)
            expected = ref_o.pose * ee_offset(g)  # (25): the EE sits at its grasp (+ free length) on the object
            np.testing.assert_allclose(ref_e.position, expected.translation, atol=1e-14)
            np.testing.assert_allclose(ref_e.rotation, expected.rotation, atol=1e-14)
        _check_derivatives(_T(), np.array([0.1, 0.6, 1.5]))
    # compliant: the free length shifts the EE reference along the grasp frame
    d = (
        ee_reference(traj.sample(0.0), grasps[2]).position
        - ee_reference(traj.sample(0.0), Grasp(2, grasps[2].placement, kind="pivot")).position
    )
    np.testing.assert_allclose(d, START.rotation @ np.array([0.0, 0.0, 0.05]), atol=1e-14)


def test_non_positive_tau_raises() -> None:
    with pytest.raises(NotPositiveError, match="tau"):
        ExponentialApproach(START, GOAL, tau=0.0)


def test_bad_sequence_raises() -> None:
    with pytest.raises(InvalidInputError, match="durations must be > 0"):
        TrajectorySequence([Hold(START), Hold(GOAL)], [-1.0])


def test_non_se3_pose_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"pinocchio\.SE3"):
        Hold(np.eye(4))


def _random_segments(rng: np.random.Generator) -> list[ExponentialApproach | PointToPoint]:
    """Segments between random poses, among them no rotation at all and a rotation of nearly pi."""
    segments: list[ExponentialApproach | PointToPoint] = []
    for k in range(40):
        R0 = pin.exp3(rng.normal(size=3))
        R1 = [pin.exp3(rng.normal(size=3)), R0.copy(), pin.exp3(np.array([0.0, 0.0, np.pi - 1e-9])) @ R0][k % 3]
        a, b = pin.SE3(R0, rng.normal(size=3)), pin.SE3(R1, rng.normal(size=3))
        t0 = float(rng.uniform(-1.0, 1.0))
        if k % 2:
            segments.append(ExponentialApproach(a, b, tau=float(rng.uniform(0.05, 2.0)), t0=t0))
        else:
            segments.append(PointToPoint(a, b, duration=float(rng.uniform(0.1, 3.0)), t0=t0))
    return segments


def test_sample_equals_the_readable_formulas_at_random_times(rng: np.random.Generator) -> None:
    """The one-product sample (Rodrigues in the basis) against p0 + s dp, exp3(s u theta) R0, s_dot d6, s_ddot d6."""
    worst = 0.0
    for tr in _random_segments(rng):
        for t in rng.uniform(-2.0, 5.0, size=15):
            fast, readable = tr.sample(float(t)), tr.sample_readable(float(t))
            for f, r in zip(fast, readable):
                assert f.shape == r.shape and f.dtype == np.float64 and f.flags.c_contiguous
                worst = max(worst, float(np.max(np.abs(f - r))))
            # the position and the derivatives are the same products as before (bit for bit), the rotation is not
            np.testing.assert_array_equal(fast.position, tr._p0 + tr._profile(float(t))[0] * tr._dp)
    assert worst <= 2e-15, worst


def test_samples_are_kernel_ready_fresh_and_print_as_references() -> None:
    tr = PointToPoint(START, GOAL, duration=2.0)
    first = tr.sample(0.4)
    kept = [x.copy() for x in first]
    tr.sample(1.3)  # a later sample writes none of the earlier one's arrays
    for x, y in zip(first, kept):
        np.testing.assert_array_equal(x, y)
    assert not any(np.shares_memory(x, y) for x in first for y in tr.sample(0.4))
    for traj in (tr, Hold(START), TrajectorySequence([Hold(START), tr], [1.0])):
        assert is_kernel_ready(traj.sample(0.5))
    assert isinstance(first, Reference) and repr(first).startswith("Reference(position=")
    assert first == Reference(*first)
    # a hand-made Reference, or one changed by _replace, is not vouched for (its fields are checked again)
    assert not is_kernel_ready(Reference(*first))
    replaced = first._replace(position=np.zeros(5))
    assert type(replaced) is Reference and not is_kernel_ready(replaced)


def _flat(ref: Reference) -> np.ndarray:
    return np.concatenate([ref.position, ref.rotation.ravel(), ref.twist, ref.acceleration])


def test_sample_into_writes_the_sample_bit_for_bit(rng: np.random.Generator) -> None:
    trajectories: list[Trajectory] = [*_random_segments(rng), Hold(START)]
    trajectories.append(TrajectorySequence([Hold(START), PointToPoint(START, GOAL, 1.0), Hold(GOAL)], [0.5, 1.0]))
    for tr in trajectories:
        into = sampler_into(tr)
        assert into is not None
        for t in rng.uniform(-1.0, 4.0, size=10):
            out = np.full(24, np.nan)
            assert into(float(t), out)
            np.testing.assert_array_equal(out, _flat(tr.sample(float(t))))


def test_sampler_into_refuses_what_would_not_write_the_sample() -> None:
    class Shifted(ExponentialApproach):
        """A subclass that changes ``sample``: its ``sample_into`` would not write it."""

        def sample(self, t: float) -> Reference:
            return super().sample(t + 1.0)

    class Own:
        def sample(self, t: float) -> Reference:
            return Hold(START).sample(t)

    assert sampler_into(Shifted(START, GOAL)) is None
    assert sampler_into(Own()) is None
    # a sequence whose active segment has none, or a Hold whose pose was replaced: False, nothing written
    seq = TrajectorySequence([Own(), Hold(GOAL)], [1.0])
    into = sampler_into(seq)
    assert into is not None
    out = np.full(24, 7.0)
    assert not into(0.5, out) and np.all(out == 7.0)
    assert into(1.5, out)
    np.testing.assert_array_equal(out, _flat(Hold(GOAL).sample(0.0)))
    hold = Hold(START)
    hold.pose = START.homogeneous
    assert not hold.sample_into(0.0, out)


EPS = float(np.finfo(float).eps)


def _stack(ref: Reference) -> np.ndarray:
    return np.concatenate([ref.position, ref.rotation.reshape(-1, 9), ref.twist, ref.acceleration], axis=1)


def test_sample_many_is_the_per_time_sample(rng: np.random.Generator) -> None:
    """Stacked samples against one ``sample`` per time, on times before, inside and after every segment."""
    trajectories: list[Trajectory] = [*_random_segments(rng), Hold(START)]
    trajectories.append(TrajectorySequence([Hold(START), PointToPoint(START, GOAL, 1.0), Hold(GOAL)], [0.5, 1.0]))
    trajectories.append(TrajectorySequence([PointToPoint(START, GOAL, 1.0), ExponentialApproach(GOAL, START)], [1.0]))
    for tr in trajectories:
        t0 = float(getattr(tr, "t0", 0.0))
        times = np.concatenate([rng.uniform(-2.0, 5.0, size=200), [t0, 0.0, 1.0, 1.5, -1e300, 1e300]])
        many = sampler_many(tr)
        assert many is not None
        got = many(times)
        for x in got:
            assert x.shape[0] == times.size and x.dtype == np.float64 and x.flags.c_contiguous
        want = np.array([_flat(tr.sample(float(t))) for t in times])
        # the same operations (equal bit for bit with the BLAS kernels measured; allowed a few units of round-off)
        np.testing.assert_allclose(_stack(got), want, rtol=4 * EPS, atol=4 * EPS)
        p, R = sample_poses(tr, times)
        np.testing.assert_allclose(p, want[:, :3], rtol=4 * EPS, atol=4 * EPS)
        np.testing.assert_allclose(R.reshape(-1, 9), want[:, 3:12], rtol=4 * EPS, atol=4 * EPS)
    empty = sampler_many(trajectories[0])
    assert empty is not None and empty(np.zeros(0)).rotation.shape == (0, 3, 3)


def test_sampler_many_refuses_what_would_not_return_the_sample(rng: np.random.Generator) -> None:
    """A subclass changing ``sample`` or only the per-time profile, or any other trajectory: one sample per time."""

    class Shifted(PointToPoint):
        def sample(self, t: float) -> Reference:
            return super().sample(t + 1.0)

    class Slower(ExponentialApproach):
        def _profile(self, t: float) -> tuple[float, float, float]:
            return super()._profile(0.5 * t)

    class Own:
        calls = 0

        def sample(self, t: float) -> Reference:
            Own.calls += 1
            return PointToPoint(START, GOAL, 2.0).sample(t)

    assert sampler_many(Shifted(START, GOAL, 1.0)) is None
    assert sampler_many(Slower(START, GOAL)) is None
    assert sampler_many(Own()) is None
    times = rng.uniform(-1.0, 3.0, size=50)
    for tr in (Shifted(START, GOAL, 1.0), Slower(START, GOAL), Own()):
        p, R = sample_poses(tr, times)
        np.testing.assert_array_equal(p, [tr.sample(float(t)).position for t in times])
        np.testing.assert_array_equal(R, [tr.sample(float(t)).rotation for t in times])
    # a sequence samples its segment without a stacked sampler one time at a time, the others at once
    Own.calls = 0
    seq = TrajectorySequence([Hold(START), Own(), Hold(GOAL)], [0.5, 1.0])
    many = sampler_many(seq)
    assert many is not None
    got = many(times)
    inside = int(np.sum((times >= 0.5) & (times < 1.5)))
    assert Own.calls == inside > 0
    want = np.array([_flat(seq.sample(float(t))) for t in times])
    np.testing.assert_allclose(_stack(got), want, rtol=4 * EPS, atol=4 * EPS)
