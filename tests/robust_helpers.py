"""Shared set-up of the robustness tests (test_measurement, test_fuzz_controllers, test_fuzz_stream): two Pandas
holding a box, every controller (MIC on both paths with three estimators, with a compliant grasp and task weights,
and its two-phase compiled tick; OIC on both paths, one-kernel and two-phase; per-arm impedance on both paths), a
drifting sequence of valid measurements and a catalogue of malformed ones."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from controllers import MIC, OIC, ImpedanceGains, PerArmImpedance, PostureTask
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.grasp import Grasp
from mic_pin.core.payload import Payload
from mic_pin.core.robots import Robot, load_robot
from mic_pin.core.trajectory import ExponentialApproach, Reference, Trajectory
from mic_pin.exceptions import InvalidInputError, NonFiniteError, ShapeError, TimeStampError

DT = 1e-3
T0 = 0.2
GAINS = ImpedanceGains(
    M_des=np.diag([5.0, 5, 5, 0.5, 0.5, 0.5]),
    k_d=np.diag([200.0, 200, 200, 20, 20, 20]),
    k_p=np.diag([400.0, 400, 400, 40, 40, 40]),
)
PAYLOAD = Payload.box(1.5, [0.3, 0.2, 0.1])
OFFSET = np.array([0.01, -0.02, 0.03])  # a compliant grasp's EE rest offset from its grasp point [m]


@functools.cache
def robots() -> tuple[Robot, ...]:
    """Two Pandas facing each other."""
    out = []
    for i in range(2):
        ang = np.pi * i
        base = pin.SE3(pin.utils.rotate("z", ang), np.array([-0.9 * np.cos(ang), -0.9 * np.sin(ang), 0.0]))
        out.append(load_robot("panda", base=base, prefix=f"arm{i}_", with_geometry=False))
    return tuple(out)


class Spiky:
    """A trajectory that returns a NaN acceleration at the times in ``bad`` (an error the checker cannot see)."""

    def __init__(self, base: Trajectory) -> None:
        self.base = base
        self.bad: set[float] = set()

    def sample(self, t: float) -> Reference:
        r = self.base.sample(t)
        if t in self.bad:
            return Reference(r.position, r.rotation, r.twist, np.full(6, np.nan))
        return r


class World:
    """The scene: initial joint states, grasps, trajectory, and ``meas(k)``, a drifting sequence (fresh copies)."""

    def __init__(self, seed: int = 7) -> None:
        rng = np.random.default_rng(seed)
        self.robots = robots()
        self.q0 = [r.q0 + 0.15 * rng.normal(size=r.nq) for r in self.robots]
        arms = [Arm(r) for r in self.robots]
        for a, q in zip(arms, self.q0):
            a.update(q, np.zeros(a.nv))
        centre = np.mean([a.position for a in arms], axis=0)
        self.obj0 = pin.SE3(pin.exp3(0.2 * rng.normal(size=3)), centre)
        self.grasps = [Grasp(i, self.obj0.actInv(a.pose)) for i, a in enumerate(arms)]
        goal = pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), centre + np.array([0.1, -0.05, 0.05]))
        self.base_trajectory = ExponentialApproach(self.obj0, goal, 0.5)
        self.rng = rng
        self.v0 = [0.3 * rng.normal(size=r.nv) for r in self.robots]
        self.tw0 = 0.1 * rng.normal(size=6)

    def meas(self, k: int, rng: np.random.Generator | None = None) -> Measurement:
        """Tick k of a drifting valid sequence (deterministic in k unless ``rng`` adds noise)."""
        g = np.random.default_rng(1000 + k) if rng is None else rng
        q = [q + k * DT * v + 1e-4 * g.normal(size=q.size) for q, v in zip(self.q0, self.v0)]
        v = [v + 0.05 * g.normal(size=v.size) for v in self.v0]
        pose = self.obj0 * pin.exp6(pin.Motion(k * DT * self.tw0 + 1e-5 * g.normal(size=6)))
        tw = self.tw0 + 0.02 * g.normal(size=6)
        wr = [5.0 * g.normal(size=6) for _ in self.robots]
        return Measurement(T0 + k * DT, q, v, pose, tw, wr)

    def controller(self, kind: str) -> Any:
        """A fresh controller of one of :data:`KINDS` (its trajectory a :class:`Spiky`)."""
        traj = Spiky(self.base_trajectory)
        arms = [Arm(r, task="full", damping=1e-6) for r in self.robots]
        post = [PostureTask(q0=r.q0, kp=7.0, kd=1.5) for r in self.robots]
        if kind.startswith(("impedance", "oic")):
            jit = not kind.endswith("_python")
            if kind.startswith("impedance"):
                fixed: Any = PerArmImpedance(arms, self.grasps, traj, GAINS, posture=post, jit=jit)
            else:
                two: dict[str, Any] = (
                    {"internal_force": np.linspace(-3.0, 3.0, 12)} if kind.startswith("oic_two") else {}
                )
                fixed = OIC(arms, PAYLOAD, self.grasps, traj, GAINS, posture=post, jit=jit, **two)
            assert (fixed.backend == "numba") == jit, fixed.backend_reason
            return fixed
        path, _, est = kind.partition(":")
        kw: dict[str, Any] = {"estimator": est or "velocity_difference", "posture": post}
        grasps = self.grasps
        if path == "mic_two_phase":
            kw["internal_force"] = np.linspace(-3.0, 3.0, 12)
        if path.startswith("mic_compliant"):  # arm 1 on a compliant grasp (its EE off the grasp point), weights W
            g = grasps[1]
            grasps = [grasps[0], Grasp(1, g.placement, "compliant", stiffness=np.full(6, 1e4), free_length=OFFSET)]
            kw["weights"] = np.linspace(1.0, 3.0, 12)
        jit = not path.endswith("_python")
        ctl = MIC(arms, PAYLOAD, grasps, traj, GAINS, jit=jit, **kw)
        assert (ctl.backend == "numba") == jit, ctl.backend_reason
        return ctl


#: every controller and path under test
KINDS = (
    "mic_numba",
    "mic_python",
    "mic_numba:commanded",
    "mic_python:commanded",
    "mic_numba:pose_difference",
    "mic_python:pose_difference",
    "mic_two_phase",
    "mic_compliant",
    "mic_compliant_python",
    "oic",
    "oic_python",
    "oic_two_phase",
    "oic_two_phase_python",
    "impedance",
    "impedance_python",
)


def same(a: ControlOutput, b: ControlOutput) -> bool:
    """Bit-for-bit equal torques and diagnostics."""
    if len(a.tau) != len(b.tau) or set(a.diagnostics) != set(b.diagnostics):
        return False
    return all(np.array_equal(x, y) for x, y in zip(a.tau, b.tau)) and all(
        np.array_equal(a.diagnostics[k], b.diagnostics[k]) for k in a.diagnostics
    )


Edit = Callable[[Measurement], Any]


def _set(field: str, value: Any, arm: int | None = None) -> Edit:
    def edit(m: Measurement) -> None:
        if arm is None:
            setattr(m, field, value() if callable(value) else value)
        else:
            getattr(m, field)[arm] = value(getattr(m, field)[arm]) if callable(value) else value

    return edit


def _entry(field: str, arm: int, index: int, value: float) -> Edit:
    def edit(m: Measurement) -> None:
        getattr(m, field)[arm][index] = value

    return edit


def _pose(fn: Callable[[pin.SE3], Any]) -> Edit:
    def edit(m: Measurement) -> None:
        m.object_pose = fn(m.object_pose)

    return edit


def _scaled_rotation(p: pin.SE3) -> Any:
    out = p.copy()
    out.rotation = 1.1 * p.rotation  # pinocchio stores it as given
    return out


def _reflected(p: pin.SE3) -> Any:
    out = p.copy()
    out.rotation = p.rotation @ np.diag([1.0, 1.0, -1.0])
    return out


def _nan_translation(p: pin.SE3) -> Any:
    out = p.copy()
    out.translation = np.array([np.nan, 0.0, 0.0])
    return out


def _nan_rotation(p: pin.SE3) -> Any:
    out = p.copy()
    R = p.rotation.copy()
    R[1, 1] = np.nan
    out.rotation = R
    return out


def _inf_rotation(p: pin.SE3) -> Any:
    out = p.copy()
    R = p.rotation.copy()
    R[0, 0] = np.inf
    out.rotation = R
    return out


def _strided(x: np.ndarray) -> np.ndarray:
    buf = np.zeros((x.size, 3))
    buf[:, 1] = x
    return buf[:, 1]


#: (case name, edit of a valid measurement, expected exception class, text the message must contain).
#: The time stamp of the edited measurement is between the last accepted one and the next (unless the case sets it).
MALFORMED: list[tuple[str, Edit, type[Exception], str]] = []
for _f, _arm in (("q", 1), ("v", 0)):
    MALFORMED += [
        (f"{_f}[{_arm}] nan", _entry(_f, _arm, 2, np.nan), NonFiniteError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] inf", _entry(_f, _arm, 0, np.inf), NonFiniteError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] -inf", _entry(_f, _arm, 6, -np.inf), NonFiniteError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] short", _set(_f, lambda x: x[:-1], _arm), ShapeError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] long", _set(_f, lambda x: np.append(x, 0.0), _arm), ShapeError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] column", _set(_f, lambda x: x[:, None], _arm), ShapeError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] scalar", _set(_f, 0.5, _arm), ShapeError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] None", _set(_f, None, _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] string", _set(_f, "abc", _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] strings", _set(_f, lambda x: [str(e) for e in x], _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] ragged", _set(_f, [[0.0, 1.0], [2.0]], _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] complex", _set(_f, lambda x: x + 0j, _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f}[{_arm}] bool", _set(_f, lambda x: x > 0, _arm), InvalidInputError, f"{_f}[{_arm}]"),
        (f"{_f} None", _set(_f, None), InvalidInputError, _f),
        (f"{_f} one arm", _set(_f, lambda: [np.zeros(7)]), InvalidInputError, _f),
        (f"{_f} string", _set(_f, "ab"), InvalidInputError, _f),
    ]
for _arm in (0, 1):
    _w = f"wrist_wrenches[{_arm}]"
    MALFORMED += [
        (f"{_w} nan", _entry("wrist_wrenches", _arm, 4, np.nan), NonFiniteError, _w),
        (f"{_w} inf", _entry("wrist_wrenches", _arm, 0, np.inf), NonFiniteError, _w),
        (f"{_w} (5,)", _set("wrist_wrenches", np.zeros(5), _arm), ShapeError, _w),
        (f"{_w} (7,)", _set("wrist_wrenches", np.zeros(7), _arm), ShapeError, _w),
        (f"{_w} (6, 1)", _set("wrist_wrenches", np.zeros((6, 1)), _arm), ShapeError, _w),
        (f"{_w} (1, 6)", _set("wrist_wrenches", np.zeros((1, 6)), _arm), ShapeError, _w),
        (f"{_w} (2, 3)", _set("wrist_wrenches", np.zeros((2, 3)), _arm), ShapeError, _w),
        (f"{_w} (3, 2)", _set("wrist_wrenches", np.zeros((3, 2)), _arm), ShapeError, _w),
        (f"{_w} scalar", _set("wrist_wrenches", 1.0, _arm), ShapeError, _w),
        (f"{_w} None", _set("wrist_wrenches", None, _arm), InvalidInputError, _w),
        (f"{_w} string", _set("wrist_wrenches", "abcdef", _arm), InvalidInputError, _w),
        (f"{_w} complex", _set("wrist_wrenches", np.zeros(6) + 1j, _arm), InvalidInputError, _w),
        (f"{_w} ragged", _set("wrist_wrenches", [[1.0, 2.0, 3.0], [4.0, 5.0]], _arm), InvalidInputError, _w),
    ]
MALFORMED += [
    ("wrist_wrenches None", _set("wrist_wrenches", None), InvalidInputError, "wrist_wrenches"),
    ("wrist_wrenches three", _set("wrist_wrenches", lambda: [np.zeros(6)] * 3), InvalidInputError, "wrist_wrenches"),
    ("object_twist nan", _set("object_twist", lambda: np.r_[np.nan, np.zeros(5)]), NonFiniteError, "object_twist"),
    ("object_twist inf", _set("object_twist", lambda: np.r_[np.zeros(5), np.inf]), NonFiniteError, "object_twist"),
    ("object_twist (5,)", _set("object_twist", np.zeros(5)), ShapeError, "object_twist"),
    ("object_twist (6, 1)", _set("object_twist", np.zeros((6, 1))), ShapeError, "object_twist"),
    ("object_twist None", _set("object_twist", None), InvalidInputError, "object_twist"),
    ("object_twist string", _set("object_twist", "abcdef"), InvalidInputError, "object_twist"),
    ("object_twist complex", _set("object_twist", np.zeros(6) + 1j), InvalidInputError, "object_twist"),
    ("object_pose 4x4 array", _pose(lambda p: p.homogeneous), InvalidInputError, "object_pose"),
    ("object_pose None", _pose(lambda p: None), InvalidInputError, "object_pose"),
    ("object_pose XYZQUAT", _pose(lambda p: pin.SE3ToXYZQUAT(p)), InvalidInputError, "object_pose"),
    ("object_pose nan translation", _pose(_nan_translation), NonFiniteError, "object_pose"),
    ("object_pose nan rotation", _pose(_nan_rotation), NonFiniteError, "object_pose"),
    ("object_pose inf rotation", _pose(_inf_rotation), NonFiniteError, "object_pose"),
    ("object_pose rotation x 1.1", _pose(_scaled_rotation), InvalidInputError, "orthonormal"),
    ("object_pose reflection", _pose(_reflected), InvalidInputError, "orthonormal"),
    ("t nan", _set("t", np.nan), TimeStampError, "last accepted time"),
    ("t inf", _set("t", np.inf), TimeStampError, "last accepted time"),
    ("t -inf", _set("t", -np.inf), TimeStampError, "last accepted time"),
    ("t 1e300", _set("t", 1e300), TimeStampError, "last accepted time"),
    ("t 10 s ahead", _set("t", T0 + 10.0), TimeStampError, "max_time_step"),
    ("t repeated", _set("t", T0 + 2 * DT), TimeStampError, "repeated or backward"),
    ("t backward", _set("t", T0), TimeStampError, "repeated or backward"),
    ("t None", _set("t", None), InvalidInputError, "t"),
    ("t array", _set("t", lambda: np.array([T0 + 2.5 * DT])), InvalidInputError, "t"),
    ("t string", _set("t", "0.2025"), InvalidInputError, "t"),
    ("t complex", _set("t", complex(T0 + 2.5 * DT, 0.0)), InvalidInputError, "t"),
    ("t bool", _set("t", True), InvalidInputError, "t"),
]
#: huge but finite inputs: accepted with a finite output or rejected with ControllerError (never a non-finite torque)
HUGE: list[tuple[str, Edit]] = [
    ("q 1e200", _entry("q", 0, 1, 1e200)),
    ("v 1e150", _entry("v", 1, 3, 1e150)),
    ("wrench 1e300", _set("wrist_wrenches", np.full(6, 1e300), 0)),
    ("wrench 1e160", _set("wrist_wrenches", np.full(6, 1e160), 1)),
    ("twist 1e200", _set("object_twist", lambda: np.full(6, 1e200))),
    ("translation 1e200", _pose(lambda p: pin.SE3(p.rotation, np.full(3, 1e200)))),
]


def malformed_tick(world: World, k: int, edit: Edit) -> Measurement:
    """The measurement of tick k - 1/2 (between two valid ones) with ``edit`` applied."""
    m = world.meas(k)
    m.t = T0 + (k - 0.5) * DT
    edit(m)
    return m


def strided(m: Measurement) -> Measurement:
    """The same measurement with every array a non-contiguous view (and the twist a list, the wrenches tuples)."""
    wrenches: list[Any] = [_strided(x) if i == 0 else tuple(x.tolist()) for i, x in enumerate(m.wrist_wrenches)]
    twist: Any = m.object_twist.tolist()
    return Measurement(
        m.t, [_strided(x) for x in m.q], [_strided(x)[::-1][::-1] for x in m.v], m.object_pose, twist, wrenches
    )


def run(ctl: Any, m: Measurement) -> ControlOutput | Exception:
    """ctl.compute(m), or the exception it raised."""
    try:
        return ctl.compute(m)
    except Exception as e:
        return e
