"""Tests of mic_pin.linear (the paper's Example 1): controllability (30), sums of roots (33)-(34), transfer functions
against (B.9)-(B.14), rigid limit (31), Routh-Hurwitz (32), steady contact force, simulation accuracy."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest

from mic_pin.exceptions import (
    DivergenceError,
    InvalidInputError,
    NonFiniteError,
    NotPositiveError,
    UnknownNameError,
)
from mic_pin.linear import (
    PAPER_CHAIN,
    ChainParams,
    ExpReference,
    ImpedanceGains,
    closed_loop,
    compare_polynomials,
    controllability_det,
    controllability_det_exact,
    controllability_det_formula,
    derived_tf,
    make_law,
    printed_tf,
    rigid_limit_tf,
    rigid_limit_tf_printed,
    routh_hurwitz_stable,
    steady_contact_force,
    sum_of_roots_formula,
    transfer_function,
    unstable_k2_intervals,
)
from mic_pin.linear.simulate import (
    IDEAL_ACTUATOR,
    Actuator,
    first_contact_time,
    oscillation,
    simulate,
    step_convergence,
)

GAINS = ImpedanceGains()


def random_chain(rng: np.random.Generator) -> ChainParams:
    """Positive parameters spread over two decades each (seeded)."""
    m = rng.uniform(1.0, 100.0, 3)
    return PAPER_CHAIN.with_(
        m1=m[0],
        m2=m[1],
        m3=m[2],
        k1=rng.uniform(1e3, 1e5),
        k2=rng.uniform(1e3, 1e5),
        b1=rng.uniform(1.0, 300.0),
        b2=rng.uniform(1.0, 300.0),
        kw=rng.uniform(1e3, 1e5),
    )


def wrong_masses(p: ChainParams, rng: np.random.Generator) -> ChainParams:
    """A controller model whose masses are off by up to ±30 %."""
    f = rng.uniform(0.7, 1.3, 3)
    return p.with_(m1=p.m1 * f[0], m2=p.m2 * f[1], m3=p.m3 * f[2])


# ---------------------------------------------------------------- controllability (29)-(30)


def test_controllability_det_matches_formula_30_numerically(rng: np.random.Generator) -> None:
    for p in [PAPER_CHAIN, PAPER_CHAIN.with_(b2=0.0), *(random_chain(rng) for _ in range(5))]:
        num, formula = controllability_det(p), controllability_det_formula(p)
        assert num == pytest.approx(formula, rel=1e-7)


def test_controllability_det_matches_formula_30_exactly(rng: np.random.Generator) -> None:
    for _ in range(4):
        m1, m2, m3, k1, k2, b1, b2 = (int(v) for v in rng.integers(1, 30, 7))
        exact = controllability_det_exact((m1, m2, m3), (k1, k2), (b1, b2))
        f = Fraction(k1**2 * k2**2 * (k1**2 * m2 * m3 + (k2 * b1**2 - k1 * b1 * b2) * (m2 + m3)), m1**6 * m2**5 * m3**3)
        assert exact == f


def test_formula_30_holds_only_in_free_motion() -> None:
    # in contact the obstacle spring changes A; (30) has no k_w and no longer gives det(C)
    free = controllability_det_exact((100, 20, 10), (260000, 20000), (325, 100))
    contact = controllability_det_exact((100, 20, 10), (260000, 20000), (325, 100), kw=100000)
    assert contact != free
    assert float(contact / free) == pytest.approx(
        controllability_det(PAPER_CHAIN, True) / controllability_det(PAPER_CHAIN), rel=1e-9
    )


# ---------------------------------------------------------------- sums of roots (33)-(34)


@pytest.mark.parametrize("law", ["mic", "oic"])
@pytest.mark.parametrize("contact", [False, True])
def test_sum_of_roots_matches_33_34(law: str, contact: bool, rng: np.random.Generator) -> None:
    for _ in range(4):
        p = random_chain(rng)
        model = wrong_masses(p, rng)
        gains = ImpedanceGains(m_des=rng.uniform(5, 200), kd=rng.uniform(10, 1e3), kp=rng.uniform(10, 1e3))
        poles = closed_loop(make_law(law, model, gains), p, contact).poles
        assert poles.sum().real == pytest.approx(sum_of_roots_formula(law, p, model, gains), rel=1e-9)


# ---------------------------------------------------------------- transfer functions (B.9)-(B.14)


@pytest.mark.parametrize("law", ["mic", "oic"])
@pytest.mark.parametrize("contact", [False, True])
def test_state_space_tf_matches_our_closed_form(law: str, contact: bool, rng: np.random.Generator) -> None:
    for p in [PAPER_CHAIN, random_chain(rng)]:
        model = wrong_masses(p, rng)
        tf = transfer_function(
            closed_loop(make_law(law, model, GAINS), p, contact), scale=GAINS.m_des * p.m1 * p.m2 * p.m3
        )
        ours = derived_tf(law, p, model, GAINS, contact)
        assert max(c.rel_error for c in compare_polynomials(tf.den, ours.den)) < 1e-10
        assert max(c.rel_error for c in compare_polynomials(tf.num, ours.num)) < 1e-7
        # the printed numerators (B.10a), (B.13a) are right
        num_printed = printed_tf(law, p, model, GAINS, contact)[0]
        assert max(c.rel_error for c in compare_polynomials(tf.num, num_printed)) < 1e-7


def printed_minus_ours(law: str, p: ChainParams, h: ChainParams, g: ImpedanceGains, contact: bool) -> np.ndarray:
    """Our diagnosis of the misprints in (B.11) and (B.14): printed Den - true Den, s^6 ... s^0."""
    kw = p.kw if contact else 0.0
    M, H = p.total_mass, h.m1 + h.m2 + h.m3
    d = np.zeros(7)
    if law == "mic":
        d[3] = h.m1 * p.m2 * kw * (g.kp - g.kd)  # s^3: "m̂1 kp m2 kw" printed for m̂1 kd m2 kw
        d[4] = -p.k2 * h.m1 * (p.m2 + p.m3) * g.kp + (M - H) * p.b1 * p.b2 * kw  # s^2: N1 lacks m̂1 (m2+m3) kp
        d[5] = p.k2 * (p.m1 + p.m2 - H) * p.b1 * kw + (M - H) * p.k1 * p.b2 * kw  # s^1: (m1+m2) b1 kw for M̂
        d[6] = (M - H) * kw * p.k1 * p.k2
    else:
        d[4] = (M - H) * p.b1 * p.b2 * kw
        d[5] = p.k2 * (M - H) * p.b1 * kw + (M - H) * p.k1 * p.b2 * kw
        d[6] = p.k2 * (M - H) * kw * p.k1
    return d


@pytest.mark.parametrize("law", ["mic", "oic"])
@pytest.mark.parametrize("contact", [False, True])
def test_printed_denominators_differ_from_state_space_by_the_diagnosed_misprints(
    law: str, contact: bool, rng: np.random.Generator
) -> None:
    for p in [PAPER_CHAIN, random_chain(rng)]:
        for model in [p, wrong_masses(p, rng)]:
            tf = transfer_function(
                closed_loop(make_law(law, model, GAINS), p, contact), scale=GAINS.m_des * p.m1 * p.m2 * p.m3
            )
            _, D, N = printed_tf(law, p, model, GAINS, contact)
            printed = np.polyadd(D, p.k2 * N)
            diff = printed - tf.den
            expected = printed_minus_ours(law, p, model, GAINS, contact)
            assert np.all(np.abs(diff - expected) <= 1e-9 * np.abs(tf.den) + 1e-6)


def test_printed_oic_is_right_with_exact_masses_but_mic_is_not() -> None:
    def worst(law: str, contact: bool) -> float:
        tf = transfer_function(
            closed_loop(make_law(law, PAPER_CHAIN, GAINS), PAPER_CHAIN, contact),
            scale=GAINS.m_des * PAPER_CHAIN.m1 * PAPER_CHAIN.m2 * PAPER_CHAIN.m3,
        )
        _, D, N = printed_tf(law, PAPER_CHAIN, PAPER_CHAIN, GAINS, contact)
        return max(c.rel_error for c in compare_polynomials(tf.den, np.polyadd(D, PAPER_CHAIN.k2 * N)))

    assert worst("oic", False) < 1e-10 and worst("oic", True) < 1e-10
    assert worst("mic", False) == pytest.approx(8.5e-5, rel=0.01)  # s^2
    assert worst("mic", True) == pytest.approx(0.0912, rel=0.01)  # s^3


# ---------------------------------------------------------------- rigid limit (31) and Routh-Hurwitz (32)


def frequency_response(law: str, p: ChainParams, model: ChainParams, contact: bool, w: np.ndarray) -> np.ndarray:
    cl = closed_loop(make_law(law, model, GAINS), p, contact)
    out = []
    for wi in w:
        s = 1j * wi
        x = np.linalg.solve(s * np.eye(6) - cl.A, cl.B @ np.array([1.0, s, s * s]))
        out.append(cl.c @ x)
    return np.asarray(out)


@pytest.mark.parametrize("law", ["mic", "oic"])
def test_rigid_limit_is_perfect_tracking_with_exact_masses(law: str) -> None:
    w = np.array([0.1, 1.0, 3.0, 10.0])
    errs = []
    for k in [1e6, 1e8, 1e10]:
        p = PAPER_CHAIN.with_(k1=k, k2=k)
        errs.append(np.max(np.abs(frequency_response(law, p, p, False, w) - 1.0)))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-5


@pytest.mark.parametrize("law", ["mic", "oic"])
def test_rigid_limit_with_wrong_masses_in_contact_is_ours_not_31(law: str, rng: np.random.Generator) -> None:
    w = np.array([0.3, 3.0, 30.0])
    p = PAPER_CHAIN.with_(k1=1e11, k2=1e11)
    model = wrong_masses(p, rng)
    g = frequency_response(law, p, model, True, w)
    ours = rigid_limit_tf(p, model, GAINS, True)(1j * w)
    paper = rigid_limit_tf_printed(p, model, GAINS, True)(1j * w)
    assert np.max(np.abs(g - ours)) < 1e-4
    assert np.max(np.abs(g - paper)) > 1e-2
    # both coincide when m̂ = m, and in free motion
    assert np.allclose(rigid_limit_tf(p, p, GAINS, True)(1j * w), rigid_limit_tf_printed(p, p, GAINS, True)(1j * w))
    assert np.allclose(
        rigid_limit_tf(p, model, GAINS, False)(1j * w), rigid_limit_tf_printed(p, model, GAINS, False)(1j * w)
    )


def test_routh_hurwitz_agrees_with_roots(rng: np.random.Generator) -> None:
    for _ in range(200):
        deg = int(rng.integers(1, 7))
        c = rng.normal(size=deg + 1)
        c[0] = abs(c[0]) + 0.1
        stable = bool(np.all(np.roots(c).real < 0))
        assert routh_hurwitz_stable(c) == stable


def test_condition_32_on_the_rigid_denominator() -> None:
    p = PAPER_CHAIN

    def stable(md: float, kd: float, kp: float) -> bool:
        M = p.total_mass
        return routh_hurwitz_stable([md * M, M * kd, M * kp])  # our rigid denominator, exact masses, free

    assert stable(100.0, 700.0, 100.0)
    assert not stable(100.0, -700.0, 100.0)
    assert not stable(100.0, 700.0, -100.0)
    assert not stable(-100.0, 700.0, 100.0)
    # (32) is sufficient, not necessary: all three negative is also Hurwitz (zeros too); m_des > 0 picks the branch
    assert stable(-100.0, -700.0, -100.0)
    assert routh_hurwitz_stable([-100.0, -700.0, -100.0])


# ---------------------------------------------------------------- error dynamics (B.4) vs (B.5)


def test_mic_enforces_only_the_mass_weighted_sum_B4_not_each_impedance_B5(rng: np.random.Generator) -> None:
    p = PAPER_CHAIN
    law = make_law("mic", p, GAINS)
    cl = closed_loop(law, p, contact=False)
    for _ in range(5):
        x = rng.normal(size=6) * 0.01 + np.r_[-0.2, -0.1, 0.01, 0, 0, 0]
        r, rd, rdd = law.reference(float(rng.uniform(0, 5)))
        xdd = (cl.A @ x + cl.B @ np.array([r, rd, rdd]) + cl.w)[3:]
        des = np.array([r - p.l1 - p.l2, r - p.l2, r])
        e, ed, edd = des - x[:3], rd - x[3:], rdd - xdd
        resid = GAINS.m_des * edd + GAINS.kd * ed + GAINS.kp * e  # f_c = 0 in free motion
        assert abs(p.masses @ resid) < 1e-9 * np.max(np.abs(p.masses * resid))  # (B.4) holds identically
        assert np.max(np.abs(resid)) > 1.0  # but (B.5) does not: each residual is far from 0


def test_law_compensation_terms_cancel_whatever_the_controller_springs() -> None:
    for name in ["mic", "oic"]:
        a = make_law(name, PAPER_CHAIN, GAINS).affine_gains()
        b = make_law(name, PAPER_CHAIN.with_(k1=1.0, k2=7.0, b1=3.0, b2=0.0), GAINS).affine_gains()
        assert np.allclose(a.gx, b.gx, rtol=1e-9, atol=1e-6)
        assert np.allclose(a.gr, b.gr, rtol=1e-9, atol=1e-6)
        assert a.gc == pytest.approx(b.gc, rel=1e-9)


# ---------------------------------------------------------------- equilibrium and simulation


@pytest.mark.parametrize("law", ["mic", "oic"])
def test_steady_contact_force_closed_form_vs_linear_equilibrium(law: str, rng: np.random.Generator) -> None:
    for p in [PAPER_CHAIN, random_chain(rng)]:
        model = wrong_masses(p, rng).with_(l1=p.l1, l2=p.l2)
        x = closed_loop(make_law(law, model, GAINS), p, True).equilibrium(1.0)
        assert x[2] > p.xw
        assert p.contact_force(x[2]) == pytest.approx(steady_contact_force(law, p, model, GAINS), rel=1e-9)


def test_mic_simulation_settles_on_the_closed_form_contact_force() -> None:
    # 20 s: at 10 s the reference still moves (k_d r' = 700 e^-10 biases f_c by ~0.08 N)
    run = simulate(make_law("mic", PAPER_CHAIN, GAINS), PAPER_CHAIN, t_end=20.0, dt=4e-4)
    last = run.t >= 18.0
    fc = steady_contact_force("mic", PAPER_CHAIN, PAPER_CHAIN, GAINS)
    assert np.mean(run.contact_force[last]) == pytest.approx(fc, abs=1e-4)
    assert np.ptp(run.contact_force[last]) < 1e-3
    assert not oscillation(run).limit_cycle


def test_simulation_matches_linear_closed_loop_in_free_motion() -> None:
    from scipy.integrate import solve_ivp

    law = make_law("oic", PAPER_CHAIN, GAINS)
    run = simulate(law, PAPER_CHAIN, actuator=IDEAL_ACTUATOR, t_end=0.5, dt=1e-4)
    cl = closed_loop(law, PAPER_CHAIN, contact=False)
    sol = solve_ivp(
        lambda t, x: cl.A @ x + cl.B @ np.array(law.reference(t)) + cl.w,
        (0.0, 0.5),
        np.array([-0.2, -0.1, 0.01, 0.0, 0.0, 0.0]),
        t_eval=run.t[::500],
        rtol=1e-11,
        atol=1e-13,
    )
    assert np.max(np.abs(sol.y.T - run.x[::500])) < 1e-8


def test_halving_the_step_changes_nothing_visible() -> None:
    gains = ImpedanceGains(kp=1000.0)  # contact at ~1.65 s
    law = make_law("oic", PAPER_CHAIN, gains)
    coarse = simulate(law, PAPER_CHAIN, t_end=2.5, dt=2e-4)
    fine = simulate(law, PAPER_CHAIN, t_end=2.5, dt=1e-4)
    sc = step_convergence(coarse, fine, PAPER_CHAIN.xw)
    assert sc.max_diff_e3 < 1e-6
    assert sc.max_diff_contact_force < 0.1
    assert sc.max_diff_t_contact < 1e-5
    assert first_contact_time(fine, PAPER_CHAIN.xw) == pytest.approx(1.6557, abs=2e-3)


def test_filter_then_saturate_bounds_the_applied_force_and_the_other_order_overshoots() -> None:
    law = make_law("mic", PAPER_CHAIN, GAINS)
    a = simulate(law, PAPER_CHAIN, t_end=1.0, dt=4e-4)
    b = simulate(law, PAPER_CHAIN, actuator=Actuator(order="saturate_then_filter"), t_end=1.0, dt=4e-4)
    assert np.max(np.abs(a.force_applied)) == pytest.approx(80.0)
    # Butterworth step overshoot exp(-pi) = 4.3 %
    assert np.max(b.force_applied) == pytest.approx(80.0 * (1 + math.exp(-math.pi)), rel=0.01)


def test_unstable_intervals_of_oic_without_object_damping() -> None:
    p = PAPER_CHAIN.with_(b2=0.0)
    iv = unstable_k2_intervals("oic", p, GAINS, contact=False, n=60)
    assert len(iv) == 1 and iv[0][0] == 100.0 and iv[0][1] == pytest.approx(2.131e5, rel=1e-3)
    assert unstable_k2_intervals("mic", PAPER_CHAIN, GAINS, contact=False, n=40) == []


# ---------------------------------------------------------------- errors


def test_non_positive_mass_raises() -> None:
    with pytest.raises(NotPositiveError, match="m2 must be > 0"):
        ChainParams(m2=0.0)


def test_negative_damping_raises() -> None:
    with pytest.raises(InvalidInputError, match="b2 must be >= 0"):
        ChainParams(b2=-1.0)


def test_non_finite_obstacle_raises() -> None:
    with pytest.raises(NonFiniteError, match="xw"):
        ChainParams(xw=float("nan"))


def test_non_positive_desired_mass_raises() -> None:
    with pytest.raises(NotPositiveError, match="m_des"):
        ImpedanceGains(m_des=-1.0)


def test_unknown_law_raises() -> None:
    with pytest.raises(UnknownNameError, match="unknown law 'pid'; valid: mic, oic"):
        make_law("pid")


def test_bad_actuator_order_raises() -> None:
    with pytest.raises(InvalidInputError, match="order must be one of"):
        Actuator(order="both")


def test_bad_step_raises() -> None:
    with pytest.raises(NotPositiveError, match="dt"):
        simulate(make_law("mic"), dt=0.0)


def test_bad_k2_range_raises() -> None:
    with pytest.raises(InvalidInputError, match="k2_range"):
        unstable_k2_intervals("mic", PAPER_CHAIN, GAINS, False, k2_range=(1e4, 1e2))


def test_short_run_for_limit_cycle_raises() -> None:
    run = simulate(make_law("mic"), t_end=1.0, dt=1e-3)
    with pytest.raises(InvalidInputError, match="shorter than two windows"):
        oscillation(run)


def test_divergence_raises() -> None:
    law = make_law("oic", PAPER_CHAIN, ImpedanceGains(kd=-5000.0))
    with pytest.raises(DivergenceError, match="diverged"):
        simulate(law, PAPER_CHAIN, actuator=IDEAL_ACTUATOR, t_end=20.0, dt=1e-3)


_make_law: Any = make_law  # the tests below pass wrong types on purpose
_Gains: Any = ImpedanceGains
_Reference: Any = ExpReference


@pytest.mark.parametrize(
    ("build", "exc", "match"),
    [
        (lambda: _make_law("mic", model="chain"), InvalidInputError, "model must be a ChainParams, got str"),
        (lambda: _make_law("mic", PAPER_CHAIN, {"kp": 1.0}), InvalidInputError, "gains must be ImpedanceGains"),
        (lambda: _make_law("oic", PAPER_CHAIN, None, "r"), InvalidInputError, "reference must be callable"),
        (lambda: _Gains(kd="abc"), InvalidInputError, "kd must be a real number"),
        (lambda: _Gains(kp=None), InvalidInputError, "kp must be a real number"),
        (lambda: _Gains(kp=1j), InvalidInputError, "kp must be a real number"),
        (lambda: _Reference(amplitude="abc"), InvalidInputError, "amplitude must be a real number"),
        (lambda: _Reference(amplitude=None), InvalidInputError, "amplitude must be a real number"),
        (lambda: _Reference(amplitude=math.inf), NonFiniteError, "amplitude"),
        (lambda: _make_law(["mic"]), UnknownNameError, r"unknown law \['mic'\]"),
        (lambda: _make_law("mic").force("a", [0.0] * 6, 0.0), InvalidInputError, "reference time t"),
        (lambda: _Reference()(-1e300), InvalidInputError, "reference time t"),
        (lambda: _make_law("mic").force(0.0, [0.0] * 3, 0.0), InvalidInputError, "x must be 6 real numbers"),
        (lambda: _make_law("oic").force(0.0, None, 0.0), InvalidInputError, "x must be 6 real numbers"),
        (lambda: _make_law("mic").force(0.0, [0.0] * 6, None), InvalidInputError, "f_c, f_o real"),
    ],
)
def test_law_inputs_raise_library_errors(build, exc: type[Exception], match: str) -> None:  # type: ignore[no-untyped-def]
    """Bad law inputs raise mic_pin errors (InvalidInputError is also a ValueError), never a bare TypeError."""
    with pytest.raises(exc, match=match) as info:
        build()
    assert not isinstance(info.value, TypeError)


def test_law_inputs_keep_their_values() -> None:
    """Validation converts but does not change valid inputs: the same force as the literal law."""
    law = make_law("mic", PAPER_CHAIN, ImpedanceGains(kd=np.float64(700.0), kp=100), ExpReference(amplitude=1))
    ref = make_law("mic")
    x = [0.1, 0.2, 0.3, 0.0, -0.1, 0.2]
    assert law.force(0.3, x, -1.0) == ref.force(0.3, x, -1.0)
    assert isinstance(law.gains.kp, float) and isinstance(law.reference.amplitude, float)
