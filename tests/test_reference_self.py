"""Hold the scipy reference (tests/reference.py) against things it did not produce.

Analytic series and closed forms derived here by hand, the energy balance, the exactly
solvable limits (no weakening; instantaneous fluidization), and grazing near the critical
drive speed. These tests do not touch granfric.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_close_pairs, assert_early_slip_asymptotics
from reference import (
    G,
    instant_fluidization_slip,
    integrate_slip,
    reference_cycle,
    reference_trajectory,
    slip_profile,
)
from scipy.integrate import quad

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
FIG2 = dict(k=134.7, M=0.0109, V=113.33e-6)
FIG5 = dict(k=1077.0, M=0.0109)


# --- early slip ----------------------------------------------------------------------------


def early_slip_series(alpha, b, F1, k, M, V, tau, g=G, order=5):
    """v(tau) to O(tau^order) (order <= 5) for n = 2, from the slip equation differentiated once:

        M v'' + b v' + k v = k V + 2 F1g alpha^2 tau exp(-(alpha tau)^2),  v(0) = v'(0) = 0

    (v'(0) = 0 because k dx = Fmax at onset). Matching powers of tau gives A2..A5.
    """
    F1g = F1 * M * g
    A2 = k * V / (2 * M)
    A3 = (2 * F1g * alpha**2 - 2 * b * A2) / (6 * M)
    A4 = -(3 * b * A3 + k * A2) / (12 * M)
    A5 = (-2 * F1g * alpha**4 - 4 * b * A4 - k * A3) / (20 * M)
    terms = {2: A2, 3: A3, 4: A4, 5: A5}
    return sum(a * tau**p for p, a in terms.items() if p <= order)


def test_early_slip_matches_taylor_series():
    """Reference velocity vs the hand-derived series at the paper's Fig 2 conditions.

    The first neglected terms are O(tau^6): relative size ~ (alpha tau)^4 + (b tau/M)^3
    + (k/M) tau^2 (b tau / M) ~ 1e-5 at tau = 3e-4 s, and ~ tau^3 smaller below.
    """
    c = reference_cycle(**PAPER, **FIG2, atol=1e-18)
    tau = np.geomspace(1e-6, 3e-4, 15)
    _, v, _ = slip_profile(c, tau)
    want = early_slip_series(PAPER["alpha"], PAPER["b"], PAPER["F1"], **FIG2, tau=tau)
    assert_close_pairs({"v(tau) early": (v, want)}, rtol=1e-5)
    # and the series is not trivially satisfied: dropping A4, A5 is visible at 3e-4 s, at
    # more than 10x the tolerance above
    cut = early_slip_series(PAPER["alpha"], PAPER["b"], PAPER["F1"], **FIG2, tau=tau, order=3)
    assert abs(v[-1] / cut[-1] - 1) > 1e-4


@pytest.mark.parametrize("V", [1e-6, 2e-6])
def test_paper_early_slip_asymptotics(V):
    """The paper's v ~ F1g alpha^2 t^3 / (3M) and F ~ Fmax + b v - (3M sqrt(F1g) alpha)^(2/3)
    v^(2/3), in the window V k/(F1g alpha^2) << t << 1/alpha.

    At V = 1 um/s (k = 134.7) the window is 2.6e-7 s << t << 6.8e-3 s. On [5e-5, 5e-4] s the
    leading corrections (series above) are: 3 k V / (2 F1g alpha^2 t) < 0.8 % from the drive,
    b t / (4 M) < 0.5 % from the viscous term, 3 (alpha t)^2 / 10 < 1.7 % from saturation,
    partly cancelling; the observed deviation must stay below their sum, 3 %. The force
    law's deviation is the same corrections times 2/3 plus (alpha t)^2 / 2 from 1 - e^{-x}
    ~ x, again below 3 %. The tolerance shrinks as the window widens, so we also require a
    far smaller deviation at the window's centre.
    """
    k, M = FIG2["k"], FIG2["M"]
    alpha, b, F1 = PAPER["alpha"], PAPER["b"], PAPER["F1"]
    F1g = F1 * M * G
    Fmax = (PAPER["F0"] + F1) * M * G
    assert V * k / (F1g * alpha**2) < 1e-5 / 10  # the window opens well below 5e-5 s
    c = reference_cycle(**PAPER, k=k, M=M, V=V, atol=1e-18)
    tau = np.geomspace(5e-5, 5e-4, 12)
    _, v, F = slip_profile(c, tau)
    assert_early_slip_asymptotics(tau, v, F, F1g=F1g, alpha=alpha, b=b, M=M, Fmax=Fmax)


# --- energy --------------------------------------------------------------------------------


def _slip_work(c, k):
    """(spring work, friction dissipation) over the slip, by adaptive quadrature on the
    dense output, split at the velocity extrema."""
    slip, sc = c["slip"], c["scaled"]
    cuts = sorted({0.0, c["slip_duration"]} | {s * sc.t0 for s, _ in slip.w_max + slip.w_min})

    def spring(tau):
        dx, v, _ = slip_profile(c, tau)
        return k * dx * v

    def friction(tau):
        _, v, F = slip_profile(c, tau)
        return F * v

    work = sum(
        quad(spring, a, b, epsabs=0, epsrel=1e-13, limit=200)[0]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
    )
    diss = sum(
        quad(friction, a, b, epsabs=0, epsrel=1e-13, limit=200)[0]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True)
    )
    return work, diss


@pytest.mark.parametrize(
    "case",
    [
        dict(**PAPER, **FIG2),
        dict(**PAPER, **FIG5, V=5.67e-3),
        dict(alpha=400.0, b=1.0, F0=0.3, F1=0.4, n=3.0, k=500.0, M=0.02, V=2e-4),
    ],
    ids=["fig2", "fig5-oscillatory", "alpha400-n3"],
)
def test_energy_balance_over_slip(case):
    """KE vanishes at onset and re-stick, so int k dx v dt = int F_d v dt over the slip."""
    c = reference_cycle(**case)
    assert c["regime"] == "stick-slip"
    work, diss = _slip_work(c, case["k"])
    assert diss > 0
    assert_close_pairs({"spring work vs dissipation": (work, diss)}, rtol=1e-8)


# --- exactly solvable limits ---------------------------------------------------------------


def test_no_weakening_no_damping_is_harmonic():
    """F1 = 0, b = 0: F = Fmax throughout, so v = V (1 - cos w0 t), w0 = sqrt(k/M). The
    velocity returns to zero tangentially at w0 t = 2 pi (a grazing re-stick) with
    v_max = 2 V and deflection amplitude 2 V / w0; dx is back at Fmax/k, so no stick."""
    k, M, V = FIG2["k"], FIG2["M"], FIG2["V"]
    w0 = math.sqrt(k / M)
    c = reference_cycle(alpha=146.99, b=0.0, F0=0.66, F1=0.0, n=2.0, k=k, M=M, V=V)
    assert c["regime"] == "stick-slip"
    # a tangential root is only determined to ~sqrt(rtol): 1e-6 relative on the duration
    assert_close_pairs(
        {
            "slip_duration": (c["slip_duration"], 2 * math.pi / w0),
            "v_max": (c["v_max"], 2 * V),
            "amplitude": (c["amplitude"], 2 * V / w0),
            "period": (c["period"], 2 * math.pi / w0),
        },
        rtol={"slip_duration": 1e-6, "v_max": 1e-9, "amplitude": 1e-9, "period": 1e-6},
    )
    tau = np.linspace(0, 0.99 * c["slip_duration"], 50)
    dx, v, _ = slip_profile(c, tau)
    Fmax = 0.66 * M * G
    assert_close_pairs(
        {
            "v(tau)": (v, V * (1 - np.cos(w0 * tau))),
            "dx(tau)": (dx, Fmax / k + V / w0 * np.sin(w0 * tau)),
        },
        rtol=0.0,
        atol={"v(tau)": 1e-10 * V, "dx(tau)": 1e-10 * Fmax / k},
    )


def test_no_weakening_with_damping_slides_steadily():
    """F1 = 0, b > 0: z = v - V obeys M z'' + b z' + k z = 0 from z = -V, z' = 0, whose
    energy k z^2 + M z'^2 starts at k V^2 and only decreases: v never returns to zero."""
    c = reference_cycle(alpha=146.99, b=0.392, F0=0.66, F1=0.0, n=2.0, **FIG2)
    assert c["regime"] == "steady-sliding"
    assert math.isnan(c["period"])


def test_amplitude_vanishes_linearly_with_weakening():
    """At a slow drive (a -> 0) the slip equations are linear in F1 and re-stick happens at
    a time independent of F1: amplitude / F1 is constant, so amplitude -> 0 with F1."""
    k, M = FIG2["k"], FIG2["M"]
    amps, durs = {}, {}
    for F1 in (0.2, 0.02, 0.002):
        c = reference_cycle(alpha=146.99, b=0.392, F0=0.44, F1=F1, n=2.0, k=k, M=M, V=1e-7)
        assert c["regime"] == "stick-slip"
        amps[F1] = c["amplitude"] / (F1 * M * G / k)
        durs[F1] = c["slip_duration"]
    assert_close_pairs(
        {
            "amplitude/F1 at F1=0.02": (amps[0.02], amps[0.2]),
            "amplitude/F1 at F1=0.002": (amps[0.002], amps[0.2]),
            "slip duration at F1=0.02": (durs[0.02], durs[0.2]),
            "slip duration at F1=0.002": (durs[0.002], durs[0.2]),
        },
        rtol=1e-3,
    )


def test_amplitude_tends_to_harmonic_value_as_F1_vanishes_without_damping():
    """b = 0: as F1 -> 0 the cycle tends to the harmonic no-weakening one (amplitude 2V/w0,
    slip 2 pi / w0), monotonically."""
    k, M, V = FIG2["k"], FIG2["M"], FIG2["V"]
    w0 = math.sqrt(k / M)
    errs = []
    for F1 in (0.02, 0.002, 0.0002, 0.00002):
        c = reference_cycle(alpha=146.99, b=0.0, F0=0.44, F1=F1, n=2.0, k=k, M=M, V=V)
        errs.append(abs(c["amplitude"] / (2 * V / w0) - 1))
    assert all(e2 < e1 for e1, e2 in zip(errs[:-1], errs[1:], strict=True)), errs
    assert errs[-1] < 0.02, errs


@pytest.mark.parametrize("n", [2.0, 1.5, 3.0])
def test_instant_fluidization_limit(n):
    """alpha -> infinity: F = F0g + b v from dx = Fmax/k, a damped half-oscillation solved in
    closed form. For finite alpha the weakening lags by int_0^inf exp(-(alpha t)^n) dt
    = Gamma(1 + 1/n)/alpha to first order, so the slip lasts T_inst + Gamma(1+1/n)/alpha +
    O(1/alpha^2); the other observables differ by O(1/alpha)."""
    base = dict(b=0.392, F0=0.44, F1=0.22, **FIG2)
    inst = instant_fluidization_slip(**base)
    lag = math.gamma(1 + 1 / n)
    second_order = {}
    for alpha in (1e3, 2e3, 4e3):
        c = reference_cycle(alpha=alpha, n=n, **base)
        assert c["regime"] == "stick-slip"
        lagged = inst["slip_duration"] + lag / alpha
        assert_close_pairs(
            {
                "dx_restick": (c["dx_restick"], inst["dx_restick"]),
                "dx_min": (c["dx_min"], inst["dx_min"]),
                "v_max": (c["v_max"], inst["v_max"]),
                "slip_duration - T_inst": (c["slip_duration"] - inst["slip_duration"], lag / alpha),
                "slip_duration": (c["slip_duration"], lagged),
            },
            rtol={
                "dx_restick": 1.0 / alpha,
                "dx_min": 1.0 / alpha,
                "v_max": 2.0 / alpha,
                "slip_duration - T_inst": 10.0 / alpha,
                "slip_duration": 250.0 / alpha**2,
            },
            context=f"n={n}, alpha={alpha}",
        )
        second_order[alpha] = c["slip_duration"] - inst["slip_duration"] - lag / alpha
    # the remainder is second order: halves of alpha quarter it (within a loose factor)
    for a1, a2 in ((1e3, 2e3), (2e3, 4e3)):
        ratio = second_order[a1] / second_order[a2]
        assert 3.0 < ratio < 5.5, (n, a1, ratio)


def test_instant_fluidization_closed_form_at_zero_drive():
    """With V -> 0 the closed form reduces to the half period pi / omega_d and
    dx_restick = (F0g - F1g exp(-beta pi / (2 omega_d)))/k (scaled damping beta)."""
    k, M = FIG2["k"], FIG2["M"]
    b, F0, F1 = 0.392, 0.44, 0.22
    inst = instant_fluidization_slip(b=b, F0=F0, F1=F1, k=k, M=M, V=1e-12)
    beta = b / math.sqrt(M * k)
    om = math.sqrt(1 - beta**2 / 4)
    t0 = math.sqrt(M / k)
    assert_close_pairs(
        {
            "slip_duration": (inst["slip_duration"], math.pi / om * t0),
            "dx_restick": (
                inst["dx_restick"],
                (F0 - F1 * math.exp(-beta * math.pi / (2 * om))) * M * G / k,
            ),
        },
        rtol=1e-8,
    )


# --- steady sliding and grazing -------------------------------------------------------------


def test_steady_sliding_never_resticks_and_settles():
    """V = 12.4 mm/s at k = 1077 (paper Fig 5c): integrated much further without the
    steady-sliding stop, the plate never re-sticks and settles at v = V with
    k dx = F0 M g + b V."""
    case = dict(**PAPER, **FIG5, V=12.4e-3)
    c = reference_cycle(**case)
    assert c["regime"] == "steady-sliding"
    sc = c["scaled"]
    slip = integrate_slip(sc, stop_when_steady=False, s_horizon=400.0)
    assert slip.ending == "horizon"
    assert min((w for _, w in slip.w_min), default=1.0) > 0
    u, w = slip(400.0)
    dx = sc.Fmax / sc.k + sc.L * u
    M, k, V = case["M"], case["k"], case["V"]
    assert_close_pairs(
        {"v": (w * sc.vel, V), "dx": (dx, (PAPER["F0"] * M * G + PAPER["b"] * V) / k)},
        rtol=1e-6,
    )


def _critical_speed(rtol_v=1e-13):
    """Bisect the drive speed between oscillatory stick-slip (5.67 mm/s) and steady
    sliding (12.4 mm/s) at k = 1077."""
    lo, hi = 5.67e-3, 12.4e-3
    assert reference_cycle(**PAPER, **FIG5, V=lo)["regime"] == "stick-slip"
    assert reference_cycle(**PAPER, **FIG5, V=hi)["regime"] == "steady-sliding"
    while hi - lo > rtol_v * hi:
        mid = 0.5 * (lo + hi)
        if reference_cycle(**PAPER, **FIG5, V=mid)["regime"] == "stick-slip":
            lo = mid
        else:
            hi = mid
    return lo, hi


@pytest.fixture(scope="module")
def critical_speed():
    return _critical_speed()


@pytest.mark.parametrize("below", [1e-7, 1e-9, 1e-11])
def test_grazing_below_critical_speed(critical_speed, below):
    """Just below the critical speed the velocity dips below zero for less than one
    default solver step. The reference must still see the re-stick, agree with a run with
    fine steps (where the sign test at step ends works on its own), and the case must
    really be grazing: the plain sign test at default steps misses it."""
    V = critical_speed[0] * (1 - below)
    case = dict(**PAPER, **FIG5, V=V)
    c = reference_cycle(**case)
    fine = reference_cycle(**case, max_step=1e-3)
    naive = reference_cycle(**case, detect_grazing=False)
    assert c["regime"] == "stick-slip"
    assert fine["regime"] == "stick-slip"
    assert naive["regime"] == "steady-sliding", "not a grazing case: the test proves nothing"
    keys = ("period", "amplitude", "v_max", "slip_duration", "stick_duration", "dx_min")
    # the re-stick root sits next to a velocity minimum, where it is only determined to
    # ~sqrt(solver tolerance): compare to 1e-6 (stick_duration: relative to the period)
    pairs = {key: (c[key], fine[key]) for key in keys}
    assert_close_pairs(pairs, rtol=1e-6, atol={"stick_duration": 1e-6 * c["period"]})


def test_just_above_critical_speed_slides(critical_speed):
    c = reference_cycle(**PAPER, **FIG5, V=critical_speed[1] * (1 + 1e-9))
    fine = reference_cycle(**PAPER, **FIG5, V=critical_speed[1] * (1 + 1e-9), max_step=1e-3)
    assert c["regime"] == fine["regime"] == "steady-sliding"


# --- trajectories ---------------------------------------------------------------------------


@pytest.mark.parametrize("V", [113.33e-6, 5e-3])
def test_trajectory_is_a_solution(V):
    """The assembled trajectory (stick formula + periodic slips) satisfies the model: x is
    continuous and non-decreasing, dx = V t - x, v = dx/dt by central differences, and
    M dv/dt = k dx - F while sliding, F = k dx <= Fmax while stuck."""
    k, M = FIG2["k"], FIG2["M"]
    c = reference_cycle(**PAPER, k=k, M=M, V=V)
    t_onset = 0.66 * M * G / (k * V)
    T = c["period"]
    # sample sliding instants in the second and third slip
    tau = np.linspace(0.05, 0.95, 37) * c["slip_duration"]
    t_mid = np.concatenate([t_onset + T + tau, t_onset + 2 * T + tau])
    h = 1e-6 * c["slip_duration"]
    tr = {dt: reference_trajectory(**PAPER, k=k, M=M, V=V, t=t_mid + dt) for dt in (-h, 0, h)}
    v_fd = (tr[h]["x"] - tr[-h]["x"]) / (2 * h)
    a_fd = (tr[h]["v"] - tr[-h]["v"]) / (2 * h)
    mid = tr[0]
    vmax = c["v_max"]
    assert_close_pairs(
        {
            "v = dx/dt": (v_fd, mid["v"]),
            "M a = k dx - F": (M * a_fd, k * mid["dx"] - mid["F"]),
            "dx = V t - x": (mid["dx"], V * mid["t"] - mid["x"]),
        },
        rtol=0.0,
        atol={
            "v = dx/dt": 1e-6 * vmax,
            "M a = k dx - F": 1e-6 * 0.66 * M * G,
            "dx = V t - x": 1e-15,
        },
    )
    # whole run over 3 cycles: monotone x, v >= 0, static friction within its limit
    t = np.linspace(0, t_onset + 3 * T, 3001)
    full = reference_trajectory(**PAPER, k=k, M=M, V=V, t=t)
    assert np.all(np.diff(full["x"]) >= -1e-15)
    assert np.all(full["v"] >= 0)
    stuck = full["v"] == 0
    assert np.all(full["F"][stuck] <= 0.66 * M * G * (1 + 1e-12))
    assert np.allclose(full["dx"][t < t_onset], V * t[t < t_onset], rtol=1e-14, atol=0)
    # stick-phase deflection is continuous with the slip's end: the stick formula just after
    # the second re-stick and the slip integration just before it agree
    assert np.any(stuck & (t > t_onset))
    t_restick = t_onset + T + c["slip_duration"]
    delta = 1e-10 * T
    ends = reference_trajectory(**PAPER, k=k, M=M, V=V, t=t_restick + np.array([-delta, delta]))
    assert ends["v"][1] == 0  # stuck again just after it
    assert abs(ends["dx"][1] - ends["dx"][0]) <= 1e-8 * c["dx_max"]
    assert abs(ends["dx"][1] - c["dx_restick"]) <= 1e-8 * c["dx_max"]


def test_assert_close_pairs_reports_every_failing_name():
    """The helper names each failing pair (not just the first), treats NaN == NaN as equal
    and NaN vs a number as a failure."""
    with pytest.raises(AssertionError) as info:
        assert_close_pairs(
            {
                "ok": (1.0, 1.0),
                "first": (1.1, 1.0),
                "second": ([1.0, 2.5], [1.0, 2.0]),
                "nan-nan": (math.nan, math.nan),
                "nan-num": (math.nan, 3.0),
            },
            rtol=1e-3,
        )
    msg = str(info.value)
    assert "3 of 5 pairs differ" in msg
    for name in ("first", "second", "nan-num"):
        assert f"{name}:" in msg
    assert "ok:" not in msg and "nan-nan:" not in msg
