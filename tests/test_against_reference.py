"""granfric's exact and smoothed solvers against the independent scipy reference.

The reference (tests/reference.py) shares no code with granfric and is itself checked in
test_reference_self.py. Cases: the paper's (Figs 2, 4, 5) and parameter sets well away
from them (other alpha, b, F0/F1, Avrami exponent n, k, M).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import assert_close_pairs
from reference import reference_cycle, reference_trajectory, slip_profile

import granfric as gf

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)

CASES = {
    # the paper's Figs 2 and 4 (Nasuno et al. Fig 3)
    "fig2": (PAPER, dict(k=134.7, M=0.0109, V=113.33e-6)),
    # the paper's Fig 5(a), (b): stick-slip and oscillatory stick-slip at k = 1077 N/m
    "fig5a": (PAPER, dict(k=1077.0, M=0.0109, V=5.67e-6)),
    "fig5b": (PAPER, dict(k=1077.0, M=0.0109, V=5.67e-3)),
    # away from the paper: slow fluidization, weak damping, n = 1.5, stiffer and heavier
    "alpha60-n1.5": (dict(alpha=60.0, b=0.1, F0=0.5, F1=0.3, n=1.5), dict(k=500.0, M=0.02, V=5e-5)),
    # fast fluidization, strong damping, large weakening, n = 3
    "alpha400-n3": (dict(alpha=400.0, b=1.0, F0=0.3, F1=0.4, n=3.0), dict(k=500.0, M=0.02, V=2e-4)),
    # light plate, small weakening, stick about as long as the slip
    "light-F1=0.1": (
        dict(alpha=250.0, b=0.2, F0=0.4, F1=0.1, n=2.0),
        dict(k=300.0, M=0.005, V=1e-3),
    ),
}

OBSERVABLES = (
    "period",
    "amplitude",
    "dx_max",
    "dx_min",
    "v_max",
    "slip_duration",
    "stick_duration",
)


# Tolerances: about 10x the worst error measured over CASES (exact solver at its defaults,
# rtol 1e-10; worst measured: period 1.7e-10, amplitude 1.8e-10, dx_max 6e-12, dx_min 4.8e-10,
# v_max 2.7e-10, slip 7e-11, stick 3.2e-10).
EXACT_RTOL = {
    "period": 2e-9,
    "amplitude": 2e-9,
    "dx_max": 6e-11,
    "dx_min": 5e-9,
    "v_max": 3e-9,
    "slip_duration": 7e-10,
    "stick_duration": 3e-9,
}
# The smoothed ODE at its default scale ε = 1e-4 (worst measured: period 4.3e-5, amplitude
# 1.4e-8, v_max 1.6e-8, slip duration 6.5e-4 at fig5b, where the slip ends in a long
# near-grazing approach that the switching layer blurs).
SMOOTH_RTOL = {"period": 4e-4, "amplitude": 1.5e-7, "v_max": 1.5e-7, "slip_duration": 6e-3}
# simulate_exact against the reference trajectory, on the scale of each variable (worst
# measured: x, dx 4.1e-9, v 1.0e-8, F 1.5e-8).
TRAJECTORY_ATOL = {"x": 4e-8, "dx": 4e-8, "v": 1e-7, "F": 1.5e-7}


def _model(name):
    p, app = CASES[name]
    return gf.FrictionParams(**p), gf.Apparatus(**app)


@pytest.fixture(scope="module")
def references():
    return {name: reference_cycle(**p, **app) for name, (p, app) in CASES.items()}


def _expected_regime(ref):
    """The reference knows stick-slip vs steady sliding; the package's documented criterion
    (granfric._results.OSCILLATORY_STICK_FRACTION = 1) calls stick-slip "oscillatory" when
    the stick lasts less than the slip."""
    if ref["regime"] == "steady-sliding":
        return "steady-sliding"
    return "oscillatory" if ref["stick_duration"] < ref["slip_duration"] else "stick-slip"


@pytest.mark.parametrize("name", list(CASES))
def test_exact_cycle_matches_reference(name, references):
    ref = references[name]
    c = gf.stick_slip_cycle(*_model(name))
    assert int(c.status) == 0, c.status_name
    assert c.regime == _expected_regime(ref)
    assert_close_pairs(
        {key: (getattr(c, key), ref[key]) for key in OBSERVABLES}, rtol=EXACT_RTOL, context=name
    )


def test_exact_cycle_steady_sliding():
    """Fig 5(c): 12.4 mm/s at k = 1077 slides steadily; the cycle observables are NaN and
    the steady deflection is (F0 M g + b V)/k."""
    p, app = PAPER, dict(k=1077.0, M=0.0109, V=12.4e-3)
    assert reference_cycle(**p, **app)["regime"] == "steady-sliding"
    c = gf.stick_slip_cycle(gf.FrictionParams(**p), gf.Apparatus(**app))
    assert int(c.status) == 0, c.status_name
    assert c.regime == "steady-sliding"
    for key in OBSERVABLES:
        assert math.isnan(float(getattr(c, key))), key
    assert_close_pairs(
        {"dx_steady": (c.dx_steady, (p["F0"] * app["M"] * 9.81 + p["b"] * app["V"]) / app["k"])},
        rtol=1e-12,
    )


@pytest.mark.parametrize("name", list(CASES))
def test_smooth_cycle_matches_reference(name, references):
    """The smoothed ODE at its default smoothing scale, within SMOOTH_RTOL."""
    ref = references[name]
    c = gf.smooth_cycle(*_model(name))
    assert int(c.status) == 0, f"{name}: status {c.status_name}"
    assert c.regime == _expected_regime(ref)
    assert_close_pairs(
        {key: (getattr(c, key), ref[key]) for key in SMOOTH_RTOL}, rtol=SMOOTH_RTOL, context=name
    )


def _sample_times(ref, V, n_uniform=100, n_per_slip=100):
    """Times over the first loading and two cycles: uniform, plus dense inside both slips
    (where a uniform grid would hardly land when the stick is long)."""
    sc = ref["scaled"]
    t_onset = sc.Fmax / (sc.k * V)
    T, Ts = ref["period"], ref["slip_duration"]
    uniform = np.linspace(0.0, t_onset + 2 * T, n_uniform, endpoint=False)[1:]
    tau = np.linspace(0.0, 1.0, n_per_slip + 2)[1:-1] * Ts
    return np.sort(np.concatenate([uniform, t_onset + tau, t_onset + T + tau]))


@pytest.mark.parametrize("name", ["fig2", "fig5b", "alpha400-n3"])
def test_exact_trajectory_matches_reference(name, references):
    p, app = CASES[name]
    ref = references[name]
    t = _sample_times(ref, app["V"])
    want = reference_trajectory(**p, **app, t=t)
    got = gf.simulate_exact(*_model(name), t)
    Fmax = (p["F0"] + p["F1"]) * app["M"] * 9.81
    scale = {"x": ref["dx_max"], "dx": ref["dx_max"], "v": ref["v_max"], "F": Fmax}
    assert_close_pairs(
        {key: (getattr(got, key), want[key]) for key in scale},
        rtol=0.0,
        atol={key: TRAJECTORY_ATOL[key] * val for key, val in scale.items()},
        context=name,
    )
    # the samples really cover sliding and sticking
    assert np.sum(want["v"] > 0) >= 2 * 90 and np.sum(want["v"] == 0) >= 10


def _onset_crossing(t, v, level):
    """First time v rises through level, by linear interpolation on samples."""
    i = int(np.flatnonzero((v[:-1] < level) & (v[1:] >= level))[0])
    return t[i] + (level - v[i]) * (t[i + 1] - t[i]) / (v[i + 1] - v[i])


@pytest.mark.parametrize("name", ["fig2", "fig5b", "alpha400-n3"])
def test_smooth_trajectory_follows_reference(name, references):
    """The smoothed ODE follows the exact motion.

    Pointwise in time the two drift apart by ~(period difference) x (cycles), which moves a
    fast slip visibly, so the checks are (i) the deflection during the sticks of the first
    loading and two cycles, within 0.2 % of dx_max, with the plate at rest (|v| < 1e-3
    v_max); (ii) the velocity profile of the second slip, each aligned at the time its
    velocity first reaches 2 % of v_max, within 1 % of v_max.
    """
    p, app = CASES[name]
    ref = references[name]
    V = app["V"]
    sc = ref["scaled"]
    t_onset = sc.Fmax / (sc.k * V)
    T, Ts, Tst = ref["period"], ref["slip_duration"], ref["stick_duration"]

    # (i) sticks: from 10 % to 90 % of each stick
    frac = np.linspace(0.1, 0.9, 40)
    t_stick = np.concatenate([frac * t_onset] + [t_onset + j * T + Ts + frac * Tst for j in (0, 1)])
    want = reference_trajectory(**p, **app, t=t_stick)
    got = gf.simulate_smooth(*_model(name), t_stick)
    assert np.all(want["v"] == 0)
    assert_close_pairs(
        {"dx while stuck": (got.dx, want["dx"]), "v while stuck": (got.v, want["v"])},
        rtol=0.0,
        atol={"dx while stuck": 2e-3 * ref["dx_max"], "v while stuck": 1e-3 * ref["v_max"]},
        context=name,
    )

    # (ii) second slip, aligned at v = 2 % v_max
    level = 0.02 * ref["v_max"]
    t_grid = t_onset + T + np.linspace(-0.05 * Ts - 2e-3 * T, 0.5 * Ts, 4001)
    v_grid = np.asarray(gf.simulate_smooth(*_model(name), t_grid).v)
    t_ref_grid = np.linspace(0.0, 0.5 * Ts, 4001)
    tau_level = _onset_crossing(
        t_ref_grid, reference_trajectory(**p, **app, t=t_onset + T + t_ref_grid)["v"], level
    )
    shift = _onset_crossing(t_grid, v_grid, level) - (t_onset + T + tau_level)
    tau = np.linspace(0.02, 0.98, 60) * Ts
    want_v = reference_trajectory(**p, **app, t=t_onset + T + tau)["v"]
    got_v = gf.simulate_smooth(*_model(name), t_onset + T + tau + shift).v
    assert_close_pairs(
        {"aligned slip velocity": (got_v, want_v)},
        rtol=0.0,
        atol=1e-2 * ref["v_max"],
        context=f"{name} (shift {shift:.3e} s)",
    )


@pytest.fixture(scope="module")
def critical_speed_fig5():
    """Critical drive speed at k = 1077 (paper parameters), bisected on the reference."""
    lo, hi = 5.67e-3, 12.4e-3
    while hi - lo > 1e-12 * hi:
        mid = 0.5 * (lo + hi)
        regime = reference_cycle(**PAPER, k=1077.0, M=0.0109, V=mid)["regime"]
        lo, hi = (mid, hi) if regime == "stick-slip" else (lo, mid)
    return lo, hi


NEAR_CRITICAL_BELOW = (-1e-6, -1e-7, -1e-8)


@pytest.fixture(scope="module")
def near_critical_references(critical_speed_fig5):
    """The reference's cycle at V = Vc (1 + side), for each side tested below."""
    out = {}
    for side in (*NEAR_CRITICAL_BELOW, 1e-6):
        V = (critical_speed_fig5[0] if side < 0 else critical_speed_fig5[1]) * (1 + side)
        out[side] = V, reference_cycle(**PAPER, k=1077.0, M=0.0109, V=V)
    return out


def test_the_near_critical_cases_include_grazing_re_sticks(near_critical_references):
    """Below Vc the re-stick is a velocity minimum that grazes zero; the reference meets it
    as such (found at the minimum, not by the sign test) in most of the cases tested, so the
    package is checked where it is hard. Which cases those are hangs on the reference's step
    placement, i.e. on rounding: -1e-6 has been met both ways, on two CPUs."""
    grazed = [near_critical_references[side][1]["slip"].grazed for side in NEAR_CRITICAL_BELOW]
    assert sum(grazed) >= 2, dict(zip(NEAR_CRITICAL_BELOW, grazed, strict=True))


@pytest.mark.parametrize("side", [*NEAR_CRITICAL_BELOW, 1e-6])
def test_exact_cycle_near_critical_speed(near_critical_references, side):
    """Just below the critical speed the velocity only grazes zero inside a solver step:
    the package must still find the re-stick (oscillatory stick-slip, observables as the
    reference's to 1e-5: the root beside a velocity minimum is ill-conditioned); just
    above, it must slide steadily."""
    V, ref = near_critical_references[side]
    c = gf.stick_slip_cycle(gf.FrictionParams(**PAPER), gf.Apparatus(k=1077.0, M=0.0109, V=V))
    assert int(c.status) == 0, c.status_name
    assert c.regime == _expected_regime(ref)
    if side < 0:
        assert ref["regime"] == "stick-slip"
        assert_close_pairs(
            {key: (getattr(c, key), ref[key]) for key in OBSERVABLES},
            rtol=1e-5,
            atol={"stick_duration": 1e-5 * ref["period"]},
            context=f"V = Vc (1 {side:+g})",
        )


def test_a_non_default_gravity_matches_the_reference():
    """g = 3.71 m/s² (Mars): F0, F1 are in units of M g, so g rescales forces and lengths."""
    p, app = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0), dict(k=134.7, M=0.0109, V=5e-5)
    ref = reference_cycle(**p, **app, g=3.71)
    c = gf.stick_slip_cycle(gf.FrictionParams(**p), gf.Apparatus(**app, g=3.71))
    assert int(c.status) == 0 and c.regime == _expected_regime(ref)
    assert_close_pairs(
        {key: (getattr(c, key), ref[key]) for key in OBSERVABLES}, rtol=EXACT_RTOL, context="g"
    )
    earth = gf.stick_slip_cycle(gf.FrictionParams(**p), gf.Apparatus(**app))
    assert abs(float(earth.period) / float(c.period) - 1) > 1e-2  # g matters


@pytest.mark.parametrize(("k", "V"), [(134.7, 1.1333e-4), (5000.0, 1e-4)])
def test_friction_velocity_loop_follows_the_reference_and_ends_on_the_slip_side(k, V):
    """Fig 4's loop: the slip branch is the reference's friction and velocity along the slip
    (measured: 1.5e-11 M g, 4e-10 of v_max); its last point, at the re-stick itself, is the
    slip side's limit v = 0, F = F0 + F1 exp(−(α τ_s)^n) (unsaturated at k = 5000: 0.465
    M g, not F0) whatever the rounding of the located re-stick; the stick branch rises
    from the reference's re-stick force (k dx_restick, measured 4e-11 M g) to F0 + F1."""
    app = dict(k=k, M=0.0109, V=V)
    cyc = reference_cycle(**PAPER, **app)
    params, apparatus = gf.FrictionParams(**PAPER), gf.Apparatus(**app)
    loop = gf.friction_velocity_loop(params, apparatus, gf.stick_slip_cycle(params, apparatus))
    frac = np.linspace(0.0, 1.0, np.asarray(loop.F_slip).size)
    _, v_ref, F_ref = slip_profile(cyc, frac * cyc["slip_duration"])
    weight = app["M"] * 9.81
    F_slip, v_slip, F_stick = (np.asarray(a) for a in (loop.F_slip, loop.v_slip, loop.F_stick))
    assert np.max(np.abs(F_slip - F_ref / weight)) < 2e-10
    assert np.max(np.abs(v_slip - v_ref)) < 4e-9 * np.max(v_ref)
    assert v_slip[-1] == 0.0
    tail = PAPER["F0"] + PAPER["F1"] * math.exp(-((PAPER["alpha"] * cyc["slip_duration"]) ** 2))
    assert abs(F_slip[-1] - tail) < 2e-10
    assert F_stick[0] == pytest.approx(k * cyc["dx_restick"] / weight, abs=4e-10)
    assert F_stick[-1] == pytest.approx(PAPER["F0"] + PAPER["F1"], abs=1e-14)
    if k == 5000.0:
        assert tail - PAPER["F0"] > 0.02  # the case where the limit is not just F0
