"""Nonlinear simulation of Example 1 under a :class:`~mic_pin.linear.laws.ChainLaw`.

The chain (27), one-sided contact (B.19), Butterworth actuator (B.18) and the ±80 N force limit.

The law is evaluated continuously (inside every Runge-Kutta stage; the paper states no controller rate) from the
true state and the exact contact force, as the paper assumes. Integration is classical fixed-step RK4 written
with plain floats; contact and saturation make the right-hand side only piecewise smooth,
so the step is checked by halving it (:func:`step_convergence`).

Actuator order. The default ``"filter_then_saturate"`` passes the command through the Butterworth filter (the
actuator's dynamics) and clips the filter output, so the force applied to m1 never leaves [-80, 80] N, which is
how the paper states the limit (``-80 <= F1 <= 80 N``). ``"saturate_then_filter"`` clips the command and filters
that; the Butterworth's 4.3 % step overshoot then lets the applied force reach about 83 N.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mic_pin.exceptions import DivergenceError, InvalidInputError, NotPositiveError
from mic_pin.linear.laws import ChainLaw
from mic_pin.linear.model import PAPER_CHAIN, PAPER_X0, ChainParams
from mic_pin.validation import as_positive, as_vector

__all__ = [
    "IDEAL_ACTUATOR",
    "ORDERS",
    "Actuator",
    "ChainRun",
    "Oscillation",
    "StepConvergence",
    "first_contact_time",
    "oscillation",
    "simulate",
    "step_convergence",
]

ORDERS = ("filter_then_saturate", "saturate_then_filter")


@dataclass(frozen=True)
class Actuator:
    """Actuator model: second-order Butterworth low-pass (B.18) and a symmetric force limit.

    Attributes:
        omega0: Filter cut-off [rad/s] (paper: 30); ``None`` for an ideal (unfiltered) actuator.
        f_max: Force limit [N] (paper: 80); ``None`` for no limit.
        order: ``"filter_then_saturate"`` (default) or ``"saturate_then_filter"``.
    """

    omega0: float | None = 30.0
    f_max: float | None = 80.0
    order: str = "filter_then_saturate"

    def __post_init__(self) -> None:
        if self.omega0 is not None:
            object.__setattr__(self, "omega0", as_positive(self.omega0, "omega0"))
        if self.f_max is not None:
            object.__setattr__(self, "f_max", as_positive(self.f_max, "f_max"))
        if self.order not in ORDERS:
            raise InvalidInputError(
                f"order must be one of {ORDERS}, got {self.order!r}", name="order", value=self.order
            )


IDEAL_ACTUATOR = Actuator(omega0=None, f_max=None)


@dataclass(frozen=True)
class ChainRun:
    """A recorded run (one sample per step, t = 0 included).

    Attributes:
        law: Law name (``"mic"`` / ``"oic"``).
        dt: Integration step [s].
        t: (T,) time [s].
        x: (T, 6) state (x1, x2, x3 [m], x1dot, x2dot, x3dot [m/s]).
        e3: (T,) object tracking error x3des - x3 [m].
        force_cmd: (T,) force the law commands [N].
        force_applied: (T,) force applied to m1 after filter and limit [N].
        contact_force: (T,) obstacle force on the object f_c (<= 0) [N].
    """

    law: str
    dt: float
    t: np.ndarray
    x: np.ndarray
    e3: np.ndarray
    force_cmd: np.ndarray
    force_applied: np.ndarray
    contact_force: np.ndarray


def simulate(
    law: ChainLaw,
    plant: ChainParams = PAPER_CHAIN,
    actuator: Actuator | None = None,
    t_end: float = 10.0,
    dt: float = 1e-4,
    x0: tuple[float, ...] | np.ndarray = PAPER_X0,
    progress: Callable[[int], None] | None = None,
) -> ChainRun:
    """Simulate ``law`` on the true ``plant`` from ``x0`` (B.20) for ``t_end`` seconds with RK4 step ``dt``.

    Args:
        law: The controller (holds its own model and the reference).
        plant: True parameters (masses, springs, free lengths, obstacle).
        actuator: Actuator model (default: the paper's, Butterworth 30 rad/s then ±80 N).
        t_end: Duration [s] (> 0).
        dt: Step [s] (> 0); the number of steps is ``round(t_end / dt)``.
        x0: Initial state (6,) [m, m/s]; the actuator filter starts at rest.
        progress: Called with the number of steps done since the last call (e.g. ``tqdm.update``).

    Raises:
        DivergenceError: The state became non-finite or larger than 1e6.
    """
    act = actuator if actuator is not None else Actuator()
    t_end = as_positive(t_end, "t_end")
    dt = as_positive(dt, "dt")
    x0v = as_vector(x0, 6, "x0")
    n = round(t_end / dt)
    if n < 1:
        raise NotPositiveError("t_end / dt (number of steps)", n)
    m1, m2, m3 = plant.m1, plant.m2, plant.m3
    k1, k2, b1, b2, l1, l2 = plant.k1, plant.k2, plant.b1, plant.b2, plant.l1, plant.l2
    kw, xw = plant.kw, plant.xw
    w0 = act.omega0
    fmax = act.f_max if act.f_max is not None else math.inf
    sat_first = act.order == "saturate_then_filter"
    sq2 = math.sqrt(2.0)
    force = law.force

    def outputs(t: float, s: list[float]) -> tuple[float, float, float]:
        x3 = s[2]
        fc = kw * (xw - x3) if x3 > xw else 0.0
        fcmd = force(t, s, fc)
        if w0 is None:
            fa = min(max(fcmd, -fmax), fmax)
        elif sat_first:
            fa = s[6]
        else:
            fa = min(max(s[6], -fmax), fmax)
        return fcmd, fa, fc

    def rhs(t: float, s: list[float]) -> list[float]:
        x1, x2, x3, v1, v2, v3, y, yd = s
        fcmd, fa, fc = outputs(t, s)
        s1 = k1 * (x2 - x1 - l1) + b1 * (v2 - v1)  # tension of spring-damper 1
        s2 = k2 * (x3 - x2 - l2) + b2 * (v3 - v2)
        if w0 is None:
            ydd = 0.0
        else:
            u = min(max(fcmd, -fmax), fmax) if sat_first else fcmd
            ydd = w0 * w0 * (u - y) - sq2 * w0 * yd
        return [v1, v2, v3, (fa + s1) / m1, (s2 - s1) / m2, (fc - s2) / m3, yd, ydd]

    state = [*map(float, x0v), 0.0, 0.0]
    T = n + 1
    t_arr = np.arange(T) * dt
    xs = np.empty((T, 6))
    fcmd_a = np.empty(T)
    fa_a = np.empty(T)
    fc_a = np.empty(T)

    def record(i: int, t: float, s: list[float]) -> None:
        xs[i] = s[:6]
        fcmd_a[i], fa_a[i], fc_a[i] = outputs(t, s)

    record(0, 0.0, state)
    chunk = max(1, n // 100)
    h2 = 0.5 * dt
    for i in range(1, T):
        t = (i - 1) * dt
        k_1 = rhs(t, state)
        k_2 = rhs(t + h2, [a + h2 * b for a, b in zip(state, k_1)])
        k_3 = rhs(t + h2, [a + h2 * b for a, b in zip(state, k_2)])
        k_4 = rhs(t + dt, [a + dt * b for a, b in zip(state, k_3)])
        state = [a + dt / 6.0 * (p + 2.0 * q + 2.0 * r + w) for a, p, q, r, w in zip(state, k_1, k_2, k_3, k_4)]
        record(i, i * dt, state)
        if i % chunk == 0:
            if not all(math.isfinite(v) and abs(v) < 1e6 for v in state):
                raise DivergenceError(
                    f"{law.name} simulation diverged (state {state})", time=i * dt, last_state=np.array(state)
                )
            if progress is not None:
                progress(chunk)
    if progress is not None and n % chunk:
        progress(n % chunk)
    r = np.array([law.reference(float(t))[0] for t in t_arr])
    return ChainRun(
        law=law.name, dt=dt, t=t_arr, x=xs, e3=r - xs[:, 2], force_cmd=fcmd_a, force_applied=fa_a, contact_force=fc_a
    )


@dataclass(frozen=True)
class StepConvergence:
    """Largest differences between a run at step dt and one at dt/2, on the common time grid.

    Attributes:
        dt: Coarse step [s].
        max_diff_e3: max |Δ e3| [m].
        max_diff_force_applied: max |Δ F1| [N].
        max_diff_contact_force: max |Δ f_c| [N].
        max_diff_t_contact: |Δ t_contact| [s] (0 when neither run touches the obstacle).
    """

    dt: float
    max_diff_e3: float
    max_diff_force_applied: float
    max_diff_contact_force: float
    max_diff_t_contact: float


def first_contact_time(run: ChainRun, xw: float) -> float | None:
    """First time [s] with x3 > xw (linear interpolation between the two samples around it), or None."""
    x3 = run.x[:, 2]
    idx = np.nonzero(x3 > xw)[0]
    if not idx.size:
        return None
    i = int(idx[0])
    if i == 0:
        return float(run.t[0])
    frac = (xw - x3[i - 1]) / (x3[i] - x3[i - 1])
    return float(run.t[i - 1] + frac * (run.t[i] - run.t[i - 1]))


def step_convergence(coarse: ChainRun, fine: ChainRun, xw: float) -> StepConvergence:
    """Compare two runs whose steps differ by a factor 2 (``fine.dt == coarse.dt / 2``)."""
    if not math.isclose(fine.dt * 2.0, coarse.dt, rel_tol=1e-9) or len(fine.t) != 2 * len(coarse.t) - 1:
        raise InvalidInputError("fine run must use half the coarse step over the same duration", name="fine")
    sub = slice(None, None, 2)
    tc, tf = first_contact_time(coarse, xw), first_contact_time(fine, xw)
    dtc = abs(tc - tf) if tc is not None and tf is not None else (0.0 if tc is tf else math.inf)
    return StepConvergence(
        dt=coarse.dt,
        max_diff_e3=float(np.max(np.abs(coarse.e3 - fine.e3[sub]))),
        max_diff_force_applied=float(np.max(np.abs(coarse.force_applied - fine.force_applied[sub]))),
        max_diff_contact_force=float(np.max(np.abs(coarse.contact_force - fine.contact_force[sub]))),
        max_diff_t_contact=dtc,
    )


@dataclass(frozen=True)
class Oscillation:
    """Sustained-oscillation test over the end of a run (the limit-cycle criterion of the reproduction note).

    x3 is detrended (least-squares line) in two windows: the last ``window`` seconds and the ``window`` seconds
    before. The run is in a limit cycle when the last window's half peak-to-peak ``amplitude_last`` exceeds
    ``min_amplitude`` [m], has not decayed by more than 20 % with respect to ``amplitude_prev``
    (``ratio >= 0.8``), and crosses its trend line at least 6 times (three periods).

    Attributes:
        amplitude_last: Half peak-to-peak of detrended x3 in the last window [m].
        amplitude_prev: The same in the window before [m].
        ratio: amplitude_last / amplitude_prev.
        crossings: Trend-line crossings in the last window.
        limit_cycle: The verdict.
    """

    amplitude_last: float
    amplitude_prev: float
    ratio: float
    crossings: int
    limit_cycle: bool


def _detrended(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    p = np.polyfit(t, y, 1)
    return np.asarray(y - np.polyval(p, t))


def oscillation(run: ChainRun, window: float = 2.0, min_amplitude: float = 1e-5) -> Oscillation:
    """Apply the limit-cycle criterion to the last ``2 window`` seconds of ``run`` (see :class:`Oscillation`)."""
    window = as_positive(window, "window")
    t_end = float(run.t[-1])
    if t_end < 2.0 * window:
        raise InvalidInputError(
            f"run of {t_end} s is shorter than two windows of {window} s", name="window", value=window
        )
    last = run.t >= t_end - window
    prev = (run.t >= t_end - 2.0 * window) & (run.t <= t_end - window)
    r_last = _detrended(run.t[last], run.x[last, 2])
    r_prev = _detrended(run.t[prev], run.x[prev, 2])
    a_last = 0.5 * float(np.ptp(r_last))
    a_prev = 0.5 * float(np.ptp(r_prev))
    ratio = a_last / a_prev if a_prev > 0.0 else (math.inf if a_last > 0.0 else 0.0)
    crossings = int(np.count_nonzero(np.diff(np.signbit(r_last))))
    verdict = a_last > min_amplitude and ratio >= 0.8 and crossings >= 6
    return Oscillation(
        amplitude_last=a_last, amplitude_prev=a_prev, ratio=ratio, crossings=crossings, limit_cycle=bool(verdict)
    )
