"""The paper's Example 2 (Fig. 7, eqs. 35-39, Appendix C, Table 1; results in Fig. 8) on the Pinocchio plant.

Two planar 2R arms (``planar_arm_1`` at the origin, ``planar_arm_2`` at (1.2, 0) m, no gravity) hold a 3 kg object
(I_G = 0.5 kg m^2) by pivots at r_e(1) = -r_e(2) = (-0.3, 0) m; arm 2 holds it through an RCC (k_e = 2e4 N/m,
b_e = 5e2 N s/m per axis, initially relaxed). Under MIC (:class:`controllers.MIC`) the object follows
x_G,des = 1 - e^(-t) m, y_G,des = 0.5 m, theta_des = theta_0 into a wall at x_w = 1.2 m met by the object's right
grasp point x_G + r_e(2) (point contact, k_w = 1e5 N/m). The controller estimates the contact force by Appendix A
(default (A.3), the backward difference of the measured object velocity; (A.4) as a second run).
Torques are clipped at +-100 N m; no actuator filter (the paper gives none for this example).

``mic-pin paper example2 --out DIR`` writes ``fig8.png`` (Fig. 8's three rows over the whole run), ``fig8_zoom.png``
(the same around the impact), ``metrics.json`` and ``replay.html``. See ``docs/reproduction_example2.md``.

Choices not fixed by the paper (all in :class:`Example2Settings`):

- orientation gains (M_des, k_d, k_p)_theta = (1 kg m^2, 30 N m s/rad, 10 N m/rad): the translational ratios
  k_d/M_des = 30 1/s, k_p/M_des = 10 1/s^2, so the theta error obeys the same characteristic polynomial;
- control at 1 kHz (zero-order hold), physics step 1e-4 s (semi-implicit Euler on Pinocchio's constrained
  dynamics);
- the printed initial angles put the EEs 0.708 m apart (not 0.6): arm 1's printed angles are kept, the object
  is placed at x_G = x_e(1) - r_e(1) (eq. 37) with theta_0 = 0, and arm 2 is solved by IK with its RCC at rest
  (:func:`mic_pin.scenarios.scenes.example2_scene`).

Sign conventions: errors e = x_des - x (the paper's); F_c is the force the wall applies on the object (so
f_c,x <= 0); the target impedance is M_des e_dd + k_d e_dot + k_p e + F_c = 0 (14), hence in steady contact
F_c = -k_p e.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mic_pin.apps._report import write_json
from mic_pin.apps.paper.example2_figures import plot_example2
from mic_pin.exceptions import InvalidInputError
from mic_pin.validation import as_positive

if TYPE_CHECKING:
    from mic_pin.core.trajectory import ExponentialApproach
    from mic_pin.scenarios.scenes import SceneSetup
    from mic_pin.sim import SimResult

__all__ = [
    "ESTIMATOR_LABELS",
    "PAPER",
    "Example2Metrics",
    "Example2Run",
    "Example2Settings",
    "Example2Signals",
    "PaperValues",
    "example2_metrics",
    "example2_signals",
    "initial_state_check",
    "plot_example2",
    "run_cli",
    "run_example2",
]

#: Appendix A estimators by their :func:`mic_pin.core.estimation.make_estimator` names.
ESTIMATOR_LABELS = {
    "velocity_difference": "(A.3) velocity difference",
    "pose_difference": "(A.4) pose second difference",
    "commanded": "(A.2) commanded acceleration",
    "desired": "desired acceleration",
}


@dataclass(frozen=True)
class PaperValues:
    """The paper's numbers for Example 2 (Appendix C, Table 1, and the Fig. 8 discussion); SI units."""

    object_mass: float = 3.0
    object_inertia: float = 0.5
    grasp_offset: float = 0.3
    rcc_stiffness: float = 2e4
    rcc_damping: float = 5e2
    M_des: float = 10.0
    k_p: float = 100.0
    k_d: float = 300.0
    wall_x: float = 1.2
    wall_stiffness: float = 1e5
    torque_limit: float = 100.0
    duration: float = 15.0
    initial_angles: tuple[float, float, float, float] = (2.7, -2.7, 1.0, 2.5)
    x_des_final: float = 1.0
    y_des: float = 0.5
    t_contact: float = 1.0
    contact_force_steady_x: float = -10.0
    final_error_x: float = 0.1


#: The paper's numbers.
PAPER = PaperValues()

FAST_DURATION = 3.0
FAST_DT = 5e-4
STEADY_WINDOW = 2.0  # [s] the "mean over the last 2 s"
IMPACT_SKIP = 0.2  # [s] estimate error is taken over t > t_contact + IMPACT_SKIP
SATURATION_WINDOW = 0.5  # [s] after the start / first contact


@dataclass(frozen=True)
class Example2Settings:
    """Everything one run depends on (defaults: the paper's values and the choices of the module docstring).

    Attributes:
        duration: Simulated time [s] (paper: 15).
        dt: Physics step [s].
        control_period: Controller period [s] (an integer multiple of ``dt``).
        estimator: Appendix-A estimator name (``velocity_difference`` = A.3, ``pose_difference`` = A.4,
            ``commanded`` = A.2, ``desired``).
        orientation_gains: (M_des, k_d, k_p) of the theta row [kg m^2, N m s/rad, N m/rad] (not in the paper).
        torque_limit: Joint torque limit [N m] (None: unlimited, for ablations).
        rcc_stiffness: RCC k_e per axis [N/m].
        rcc_damping: RCC b_e per axis [N s/m].
        wall_stiffness: k_w [N/m].
        wall_x: Obstacle position x_w [m].
    """

    duration: float = PAPER.duration
    dt: float = 1e-4
    control_period: float = 1e-3
    estimator: str = "velocity_difference"
    orientation_gains: tuple[float, float, float] = (1.0, 30.0, 10.0)
    torque_limit: float | None = PAPER.torque_limit
    rcc_stiffness: float = PAPER.rcc_stiffness
    rcc_damping: float = PAPER.rcc_damping
    wall_stiffness: float = PAPER.wall_stiffness
    wall_x: float = PAPER.wall_x

    def __post_init__(self) -> None:
        for name in ("duration", "dt", "control_period", "rcc_stiffness", "rcc_damping", "wall_stiffness"):
            object.__setattr__(self, name, as_positive(getattr(self, name), f"Example2Settings.{name}"))
        if self.estimator not in ESTIMATOR_LABELS:
            raise InvalidInputError(
                f"unknown estimator {self.estimator!r}; valid: {', '.join(ESTIMATOR_LABELS)}",
                name="estimator",
                value=self.estimator,
            )
        g = tuple(float(x) for x in self.orientation_gains)
        if len(g) != 3:
            raise InvalidInputError(
                f"orientation_gains must be (M_des, k_d, k_p), got {self.orientation_gains!r}",
                name="orientation_gains",
                value=self.orientation_gains,
            )
        object.__setattr__(self, "orientation_gains", g)
        if self.torque_limit is not None:
            object.__setattr__(self, "torque_limit", as_positive(self.torque_limit, "Example2Settings.torque_limit"))


@dataclass(frozen=True)
class Example2Signals:
    """The Fig. 8 signals of one run, from the plant's truth and the controller's estimate.

    Attributes:
        t: Time [s], (T,).
        e: Object error x_des - x in (x [m], y [m], theta [rad]), (T, 3).
        e_dot: Velocity error [m/s, m/s, rad/s], (T, 3).
        contact_force: True wall force on the object (f_x, f_y [N], n_z [N m] about the CoM), (T, 3).
        contact_estimate: The controller's F_c_hat in the same rows, (T, 3).
        tau: Per arm applied (saturated) joint torques [N m], (T, 2) each.
        tau_cmd: Per arm commanded torques [N m].
        reference: Desired (x, y, theta) [m, m, rad], (T, 3).
    """

    t: np.ndarray
    e: np.ndarray
    e_dot: np.ndarray
    contact_force: np.ndarray
    contact_estimate: np.ndarray
    tau: list[np.ndarray]
    tau_cmd: list[np.ndarray]
    reference: np.ndarray

    @property
    def estimate_error(self) -> np.ndarray:
        """F_c_hat - F_c, (T, 3)."""
        return self.contact_estimate - self.contact_force


@dataclass(frozen=True)
class Example2Metrics:
    """What ``metrics.json`` holds (units in brackets; None where a quantity does not exist, e.g. no contact).

    Attributes:
        t_contact: First tick with a non-zero wall force [s].
        final_error: Object error at the end {x [m], y [m], theta [rad]}.
        contact_force_steady: Mean wall force over the last 2 s {x, y} [N].
        minus_kp_ex_steady: -k_p e_x averaged over the same window [N] (the paper's -10 N prediction).
        estimate_error_max_after_impact: max |F_c_hat - F_c| (norm of the force rows) over t > t_contact + 0.2 s
            [N].
        estimate_error_max_impact: the same over [t_contact, t_contact + 0.2 s] [N].
        estimate_error_max_before_contact: the same over [0.02 s, t_contact) [N] (the first ticks have no
            difference history).
        contact_force_peak: Largest |f_c,x| [N].
        contact_lost_after_first_touch: Whether the object left the wall again (a bounce).
        torque_saturated: {start, contact}: any joint's applied torque at its limit within 0.5 s of t = 0 / of
            t_contact.
        saturation_intervals: Per arm, [first, last] time at the limit within each window [s].
        theta_error_max: Largest |e_theta| [rad] and when (``theta_error_max_time`` [s]).
        torque_transient_end: Per arm, the time after t_contact [s] after which |d tau/dt| stays below 50 N m/s
            (the impact transient of Fig. 8's torque plots).
        torque_settled: Per arm, the time after t_contact [s] after which every joint stays within 2 N m of its
            final torque.
        impedance_residual: The target impedance (14) along the run, M_des e_dd + k_d e_dot + k_p e + F_c per
            row (x, y [N], theta [N m]; e_dd by central differences of e_dot): its largest magnitude in free
            motion once the start-up saturation is over (``free``: 0.5 s < t < t_contact - 0.01 s) and in contact
            after the impact (``contact``: t > t_contact + 0.5 s), beside the largest single term there
            (``*_scale``).
    """

    t_contact: float | None
    final_error: dict[str, float]
    contact_force_steady: dict[str, float]
    minus_kp_ex_steady: float
    estimate_error_max_after_impact: float | None
    estimate_error_max_impact: float | None
    estimate_error_max_before_contact: float
    contact_force_peak: float
    contact_lost_after_first_touch: bool
    torque_saturated: dict[str, bool]
    saturation_intervals: dict[str, list[list[float] | None]]
    theta_error_max: float
    theta_error_max_time: float
    torque_transient_end: list[float | None]
    torque_settled: list[float | None]
    impedance_residual: dict[str, dict[str, float] | None]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


@dataclass
class Example2Run:
    """One simulated run of Example 2.

    Attributes:
        settings: What was run.
        result: The plant's record (:class:`mic_pin.sim.SimResult`).
        signals: The Fig. 8 signals.
        metrics: The metrics.
        setup: The scene and its initial state (:class:`mic_pin.scenarios.scenes.SceneSetup`).
        wall_time: Simulation wall time [s].
    """

    settings: Example2Settings
    result: SimResult
    signals: Example2Signals
    metrics: Example2Metrics
    setup: SceneSetup
    wall_time: float


# ------------------------------------------------------------------------------------------------------ the run
def _reference() -> ExponentialApproach:
    from mic_pin.core.trajectory import ExponentialApproach, planar_pose

    y = PAPER.y_des
    return ExponentialApproach(planar_pose(0.0, y, 0.0), planar_pose(PAPER.x_des_final, y, 0.0), tau=1.0)


def _controller(setup: SceneSetup, settings: Example2Settings, kind: str = "mic") -> Any:
    """Example 2's controller: MIC (the paper's), or OIC / per-arm impedance with the same gains and reference.

    ``kind``: ``"mic"`` (default), ``"oic"`` or ``"impedance"``.
    """
    from controllers import MIC, OIC, ImpedanceGains, PerArmImpedance
    from mic_pin.core.arm import Arm
    from mic_pin.core.payload import Payload

    scene = setup.scene
    arms = [Arm(r, task="planar_position") for r in scene.robots]
    m, I_G = PAPER.object_mass, PAPER.object_inertia
    payload = Payload(mass=m, inertia=np.diag([I_G, I_G, I_G]), name="object model")
    Mr, kdr, kpr = settings.orientation_gains
    Md, kd, kp = PAPER.M_des, PAPER.k_d, PAPER.k_p
    gains = ImpedanceGains(M_des=np.diag([Md, Md, Mr]), k_d=np.diag([kd, kd, kdr]), k_p=np.diag([kp, kp, kpr]))
    if kind == "impedance":
        return PerArmImpedance(arms, scene.grasps, _reference(), gains, task="planar")
    return (OIC if kind == "oic" else MIC)(
        arms,
        payload,
        scene.grasps,
        _reference(),
        gains,
        task="planar",
        gravity=np.zeros(3),
        estimator=settings.estimator,
    )


def run_example2(
    duration: float = 15.0,
    *,
    dt: float = 1e-4,
    control_period: float = 1e-3,
    estimator: str = "velocity_difference",
    progress: bool = True,
    settings: Example2Settings | None = None,
    **overrides: Any,
) -> Example2Run:
    """Simulate Example 2 under MIC and compute its metrics.

    Args:
        duration: Simulated time [s] (paper: 15).
        dt: Physics step [s].
        control_period: Controller period [s].
        estimator: Appendix-A estimator (see :class:`Example2Settings`).
        progress: Show a progress bar on stderr.
        settings: A complete :class:`Example2Settings` (then the arguments above and ``overrides`` are ignored).
        **overrides: Further :class:`Example2Settings` fields (``orientation_gains``, ``torque_limit``,
            ``rcc_stiffness``, ...).

    Returns:
        The :class:`Example2Run`.

    Raises:
        InvalidInputError: bad settings; the simulator's errors if the run fails.
    """
    from mic_pin.scenarios.scenes import example2_scene
    from mic_pin.sim import Simulator

    if settings is None:
        settings = Example2Settings(
            duration=duration, dt=dt, control_period=control_period, estimator=estimator, **overrides
        )
    setup = example2_scene(
        rcc_stiffness=settings.rcc_stiffness,
        rcc_damping=settings.rcc_damping,
        wall_x=settings.wall_x,
        wall_stiffness=settings.wall_stiffness,
        torque_limit=math.inf if settings.torque_limit is None else settings.torque_limit,
        cutoff=None,
    )  # None in the scene would mean the URDF efforts (100 N m)
    ctl = _controller(setup, settings)
    sim = Simulator(setup.scene, dt=settings.dt, control_period=settings.control_period)
    t0 = time.perf_counter()
    result = sim.run(ctl, settings.duration, setup.state, progress=progress)
    wall = time.perf_counter() - t0
    signals = example2_signals(result)
    metrics = example2_metrics(signals, settings)
    return Example2Run(settings=settings, result=result, signals=signals, metrics=metrics, setup=setup, wall_time=wall)


def example2_signals(result: SimResult) -> Example2Signals:
    """Fig. 8's signals from a recorded run: errors from the plant's truth against the reference."""
    t = np.asarray(result["t"], dtype=float)
    ref = _reference()
    pos = np.asarray(result["object_position"], dtype=float)
    quat = np.asarray(result["object_quaternion"], dtype=float)
    tw = np.asarray(result["object_twist"], dtype=float)
    theta = 2.0 * np.arctan2(quat[:, 2], quat[:, 3])  # rotation about z: q = (0, 0, sin th/2, cos th/2)
    des = np.zeros((t.size, 3))
    des_dot = np.zeros((t.size, 3))
    for k, tk in enumerate(t):
        s = ref.sample(float(tk))
        des[k] = [s.position[0], s.position[1], math.atan2(s.rotation[1, 0], s.rotation[0, 0])]
        des_dot[k] = [s.twist[0], s.twist[1], s.twist[5]]
    e = des - np.column_stack([pos[:, 0], pos[:, 1], theta])
    e[:, 2] = np.mod(e[:, 2] + np.pi, 2 * np.pi) - np.pi
    e_dot = des_dot - tw[:, [0, 1, 5]]
    fc = np.asarray(result["contact_force"], dtype=float)[:, [0, 1, 5]]
    fh = np.asarray(result["ctrl/F_c_hat"], dtype=float)
    n = sum(1 for k in result.series if k.startswith("tau_cmd"))
    return Example2Signals(
        t=t,
        e=e,
        e_dot=e_dot,
        contact_force=fc,
        contact_estimate=fh,
        tau=[np.asarray(result[f"tau{i}"]) for i in range(n)],
        tau_cmd=[np.asarray(result[f"tau_cmd{i}"]) for i in range(n)],
        reference=des,
    )


def _last_exceed(t: np.ndarray, mask: np.ndarray, after: float) -> float | None:
    """The last time > ``after`` where ``mask`` holds, minus ``after``; 0 if never (None if t ends before)."""
    if t[-1] <= after:
        return None
    idx = np.nonzero(mask & (t > after))[0]
    return float(t[idx[-1]] - after) if idx.size else 0.0


def example2_metrics(sig: Example2Signals, settings: Example2Settings) -> Example2Metrics:
    """The metrics of :class:`Example2Metrics` from a run's signals."""
    t = sig.t
    fc = sig.contact_force
    touching = np.abs(fc[:, 0]) > 0.0
    t_c = float(t[np.argmax(touching)]) if touching.any() else None
    err = np.linalg.norm(sig.estimate_error[:, :2], axis=1)
    last = t >= t[-1] - STEADY_WINDOW
    kp = PAPER.k_p
    Md, kd = PAPER.M_des, PAPER.k_d
    lim = settings.torque_limit
    sat_any: dict[str, bool] = {"start": False, "contact": False}
    intervals: dict[str, list[list[float] | None]] = {"start": [], "contact": []}
    windows = {"start": 0.0, "contact": t_c}
    for key, t0 in windows.items():
        for tau in sig.tau:
            if lim is None or t0 is None:
                intervals[key].append(None)
                continue
            at = np.any(np.abs(tau) >= lim * (1.0 - 1e-9), axis=1) & (t >= t0) & (t <= t0 + SATURATION_WINDOW)
            if at.any():
                sat_any[key] = True
                ts = t[at]
                intervals[key].append([float(ts[0]), float(ts[-1])])
            else:
                intervals[key].append(None)
    transient: list[float | None] = []
    settled: list[float | None] = []
    for tau in sig.tau:
        if t_c is None:
            transient.append(None)
            settled.append(None)
            continue
        rate = np.zeros(t.size)
        rate[1:] = np.abs(np.diff(tau, axis=0)).max(axis=1) / np.diff(t)
        transient.append(_last_exceed(t, rate > 50.0, t_c))
        settled.append(_last_exceed(t, np.abs(tau - tau[-1]).max(axis=1) > 2.0, t_c))
    # the target impedance (14) along the run: M_des e_dd + k_d e_dot + k_p e + F_c
    Mr, kdr, kpr = settings.orientation_gains
    Mv, kdv, kpv = np.array([Md, Md, Mr]), np.array([kd, kd, kdr]), np.array([kp, kp, kpr])
    e_dd = np.gradient(sig.e_dot, t, axis=0)
    terms = np.stack([Mv * e_dd, kdv * sig.e_dot, kpv * sig.e, fc])
    resid = terms.sum(axis=0)
    t_end = float(t[-1]) - 0.01
    spans = {
        "free": (0.5, (t_c if t_c is not None else t_end + 0.01) - 0.01),
        "contact": ((t_c + 0.5) if t_c is not None else math.inf, t_end),
    }
    residual: dict[str, dict[str, float] | None] = {}
    for key, (lo, hi) in spans.items():
        m = (t > lo) & (t < hi)
        if not m.any():
            residual[key] = None
            continue
        row: dict[str, float] = {}
        for j, nm in enumerate(("x", "y", "theta")):
            row[nm] = float(np.abs(resid[m, j]).max())
            row[f"{nm}_scale"] = float(np.abs(terms[:, m, j]).max())
        residual[key] = row
    after = t > t_c + IMPACT_SKIP if t_c is not None else np.zeros(t.size, bool)
    impact = (t >= t_c) & (t <= t_c + IMPACT_SKIP) if t_c is not None else np.zeros(t.size, bool)
    before = (t >= 0.02) & (t < t_c if t_c is not None else True)
    i_th = int(np.argmax(np.abs(sig.e[:, 2])))
    return Example2Metrics(
        t_contact=t_c,
        final_error={"x": float(sig.e[-1, 0]), "y": float(sig.e[-1, 1]), "theta": float(sig.e[-1, 2])},
        contact_force_steady={"x": float(fc[last, 0].mean()), "y": float(fc[last, 1].mean())},
        minus_kp_ex_steady=float(-kp * sig.e[last, 0].mean()),
        estimate_error_max_after_impact=float(err[after].max()) if after.any() else None,
        estimate_error_max_impact=float(err[impact].max()) if impact.any() else None,
        estimate_error_max_before_contact=float(err[before].max()) if before.any() else 0.0,
        contact_force_peak=float(np.abs(fc[:, 0]).max()),
        contact_lost_after_first_touch=bool(t_c is not None and not touching[np.argmax(touching) :].all()),
        torque_saturated=sat_any,
        saturation_intervals=intervals,
        theta_error_max=float(abs(sig.e[i_th, 2])),
        theta_error_max_time=float(t[i_th]),
        torque_transient_end=transient,
        torque_settled=settled,
        impedance_residual=residual,
    )


def initial_state_check(setup: SceneSetup | None = None) -> dict[str, Any]:
    """The printed initial angles against the grasp geometry, and the state actually used.

    Returns a dict with the EE positions [m] at the printed angles, their distance (0.6 m needed), the RCC
    stretch it would imply, and the object pose and arm-2 angles of the consistent initial state.
    """
    import pinocchio as pin

    from mic_pin.scenarios.scenes import PAPER_EXAMPLE2_INITIAL, example2_scene

    if setup is None:
        setup = example2_scene()
    q = PAPER_EXAMPLE2_INITIAL
    ees = []
    for r, qq in zip(setup.scene.robots, (q[:2], q[2:])):
        data = r.model.createData()
        pin.framesForwardKinematics(r.model, data, np.array(qq, dtype=float))
        ees.append(data.oMf[r.ee_frame_id].translation[:2].copy())
    d = float(np.linalg.norm(ees[1] - ees[0]))
    gap = 2.0 * PAPER.grasp_offset
    st = setup.state
    p = st.object_pose.translation
    return {
        "printed_angles": list(q),
        "ee_positions_at_printed_angles": [e.tolist() for e in ees],
        "ee_distance_at_printed_angles": d,
        "grasp_distance_required": gap,
        "rcc_stretch_if_printed": d - gap,
        "rcc_force_if_printed": PAPER.rcc_stiffness * (d - gap),
        "used": {
            "arm1_q": st.q[0].tolist(),
            "arm2_q": st.q[1].tolist(),
            "object_xy": p[:2].tolist(),
            "theta0": float(math.atan2(st.object_pose.rotation[1, 0], st.object_pose.rotation[0, 0])),
        },
        "notes": setup.notes,
    }


# ------------------------------------------------------------------------------------------------------ CLI
def _summary(run: Example2Run) -> dict[str, Any]:
    m = run.metrics
    return {
        "estimator": run.settings.estimator,
        "label": ESTIMATOR_LABELS[run.settings.estimator],
        "estimate_error_max_after_impact": m.estimate_error_max_after_impact,
        "estimate_error_max_impact": m.estimate_error_max_impact,
        "estimate_error_max_before_contact": m.estimate_error_max_before_contact,
        "t_contact": m.t_contact,
        "final_error": m.final_error,
        "contact_force_steady": m.contact_force_steady,
        "wall_time": run.wall_time,
    }


def run_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``mic-pin paper example2``: figures, ``metrics.json``, ``replay.html``; returns the metrics.

    ``--fast``: 3 s at a 5e-4 s physics step (the steady-state keys then describe t in [1, 3] s, not a steady
    state). Both runs use the same settings except the estimator: (A.3) drives the main metrics, (A.4) is
    reported under ``estimators``.
    """
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fast = bool(getattr(args, "fast", False))
    progress = not bool(getattr(args, "no_progress", False))
    duration = FAST_DURATION if fast else PAPER.duration
    dt = FAST_DT if fast else 1e-4
    main = run_example2(duration, dt=dt, estimator="velocity_difference", progress=progress)
    other = run_example2(duration, dt=dt, estimator="pose_difference", progress=progress)
    plot_example2(main, out / "fig8.png", others={"pose_difference": other})
    tc = main.metrics.t_contact
    if tc is not None:
        plot_example2(
            main,
            out / "fig8_zoom.png",
            others={"pose_difference": other},
            window=(max(0.0, tc - 0.1), min(float(main.signals.t[-1]), tc + 0.7)),
        )
    from mic_pin.viz import replay_from_result

    replay_from_result(
        main.result,
        main.setup.scene.robots,
        main.setup.scene.payload,
        out / "replay.html",
        title="mic-pin: the paper's Example 2 under MIC",
        arrow_scale=0.01,
    )
    metrics: dict[str, Any] = main.metrics.to_dict()
    metrics.update(
        {
            "estimator": main.settings.estimator,
            "estimators": {r.settings.estimator: _summary(r) for r in (main, other)},
            "settings": asdict(main.settings),
            "initial_state": initial_state_check(main.setup),
            "wall_time": main.wall_time,
            "fast": fast,
            "paper": {
                "t_contact": PAPER.t_contact,
                "contact_force_steady_x": PAPER.contact_force_steady_x,
                "final_error_x": PAPER.final_error_x,
            },
        }
    )
    write_json(out / "metrics.json", metrics)
    return metrics
