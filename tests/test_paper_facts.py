"""What the paper states, checked on granfric (Furukawa & Hayakawa, "A Simple Model for
Sheared Granular Layers"; the experiments are Nasuno et al., PRE 58, 2161 (1998)).

Each expectation comes from the paper's text or from a derivation here, never from
numbers the package produced earlier.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_close_pairs, assert_early_slip_asymptotics
from reference import G, reference_cycle, slip_profile

import granfric as gf

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
M = 0.0109


def _paper():
    return gf.FrictionParams.paper()


def test_paper_parameters():
    p = _paper()
    assert_close_pairs({key: (getattr(p, key), val) for key, val in PAPER.items()}, rtol=0.0)


@pytest.mark.parametrize(
    "V, regime",
    [(5.67e-6, "stick-slip"), (5.67e-3, "oscillatory"), (12.4e-3, "steady-sliding")],
    ids=["fig5a", "fig5b", "fig5c"],
)
def test_fig5_regimes(V, regime):
    """Fig 5, k = 1077 N/m, M = 10.9 g: 5.67 um/s typical stick-slip, 5.67 mm/s
    oscillatory stick-slip, 12.4 mm/s steady sliding — from both solvers."""
    app = gf.Apparatus(k=1077.0, M=M, V=V)
    exact = gf.stick_slip_cycle(_paper(), app)
    smooth = gf.smooth_cycle(_paper(), app)
    assert (exact.regime, smooth.regime) == (regime, regime)


def test_period_goes_as_inverse_drive_speed_and_amplitude_is_constant():
    """ "In an usual stick-slip regime, the period behaves as V^-1 and the amplitude of
    dx(t) is almost constant" (k = 134.7 N/m, slow drive 1-10 um/s)."""
    app = dict(k=134.7, M=M)
    Vs = [1e-6, 2e-6, 5e-6, 1e-5]
    cycles = [gf.stick_slip_cycle(_paper(), gf.Apparatus(**app, V=V)) for V in Vs]
    assert all(c.regime == "stick-slip" for c in cycles)
    TV = [float(c.period) * V for c, V in zip(cycles, Vs, strict=True)]
    amp = [float(c.amplitude) for c in cycles]
    pairs = {}
    for i in range(1, len(Vs)):
        pairs[f"T*V at {Vs[i]:g} vs {Vs[0]:g}"] = (TV[i], TV[0])
        pairs[f"amplitude at {Vs[i]:g} vs {Vs[0]:g}"] = (amp[i], amp[0])
    assert_close_pairs(pairs, rtol=1e-2)
    # T V is the deflection the drive must rebuild, nearly the amplitude itself
    assert_close_pairs({"T*V vs amplitude": (TV[0], amp[0])}, rtol=1e-2)


def test_slip_velocity_profile_hardly_depends_on_drive_speed():
    """Fig 3 / Nasuno Fig 11: at k = 135 N/m the instantaneous slip velocity is hardly
    changed by V. The package's v(tau) in the second slip for V = 50, 113, 200 um/s agree
    within 3 % of the peak velocity, and the V = 113 um/s profile matches the reference."""
    k = 135.0
    Fmax = (PAPER["F0"] + PAPER["F1"]) * M * G
    profiles, cycles = {}, {}
    for V in (50e-6, 113e-6, 200e-6):
        app = gf.Apparatus(k=k, M=M, V=V)
        c = gf.stick_slip_cycle(_paper(), app)
        assert c.regime == "stick-slip"
        cycles[V] = c
    Ts = min(float(c.slip_duration) for c in cycles.values())
    tau = np.linspace(0.0, 1.0, 120)[1:-1] * Ts
    for V, c in cycles.items():
        t_onset = Fmax / (k * V)
        tr = gf.simulate_exact(
            _paper(), gf.Apparatus(k=k, M=M, V=V), t_onset + float(c.period) + tau
        )
        profiles[V] = np.asarray(tr.v)
    v_peak = float(cycles[113e-6].v_max)
    assert_close_pairs(
        {
            "v(tau) at 50 um/s": (profiles[50e-6], profiles[113e-6]),
            "v(tau) at 200 um/s": (profiles[200e-6], profiles[113e-6]),
        },
        rtol=0.0,
        atol=0.03 * v_peak,
    )
    ref = reference_cycle(**PAPER, k=k, M=M, V=113e-6)
    _, v_ref, _ = slip_profile(ref, tau)
    assert_close_pairs(
        {"v(tau) vs reference": (profiles[113e-6], v_ref)}, rtol=0.0, atol=1e-6 * v_peak
    )


def _first_slip(V, tau, k=134.7):
    app = gf.Apparatus(k=k, M=M, V=V)
    Fmax = (PAPER["F0"] + PAPER["F1"]) * M * G
    t_onset = Fmax / (k * V)
    return gf.simulate_exact(_paper(), app, t_onset + tau), Fmax


def test_early_slip_asymptotics_on_exact_trajectory():
    """Paper, after Fig 4: for V k/(F1 alpha^2) << t << 1/alpha, v ~ F1 alpha^2 t^3/(3M) and
    F ~ Fmax + b v - (3 M sqrt(F1) alpha)^(2/3) v^(2/3) (F1 in N). At V = 1 um/s and
    k = 134.7 the window is 2.6e-7 s << t << 6.8e-3 s; on [5e-5, 5e-4] s the leading
    corrections (drive 3kV/(2F1 alpha^2 t), viscous b t/(4M), saturation 3(alpha t)^2/10) sum
    to below 3 %, and to ~0.3 % at 1.6e-4 s."""
    alpha, b = PAPER["alpha"], PAPER["b"]
    F1g = PAPER["F1"] * M * G
    tau = np.geomspace(5e-5, 5e-4, 12)
    tr, Fmax = _first_slip(1e-6, tau)
    assert_early_slip_asymptotics(tau, tr.v, tr.F, F1g=F1g, alpha=alpha, b=b, M=M, Fmax=Fmax)


def test_early_slip_series_on_exact_trajectory():
    """At the paper's V = 113.33 um/s the t^3 law's window is narrow, but the full series
    of M v'' + b v' + k v = k V + 2 F1 alpha^2 t exp(-(alpha t)^2), v(0) = v'(0) = 0,
    v = A2 t^2 + A3 t^3 + A4 t^4 + A5 t^5 + O(t^6), holds to 1e-5 for t <= 3e-4 s."""
    V, k = 113.33e-6, 134.7
    alpha, b = PAPER["alpha"], PAPER["b"]
    F1g = PAPER["F1"] * M * G
    tau = np.geomspace(1e-4, 3e-4, 8)
    tr, _ = _first_slip(V, tau, k=k)
    A2 = k * V / (2 * M)
    A3 = (2 * F1g * alpha**2 - 2 * b * A2) / (6 * M)
    A4 = -(3 * b * A3 + k * A2) / (12 * M)
    A5 = (-2 * F1g * alpha**4 - 4 * b * A4 - k * A3) / (20 * M)
    series = A2 * tau**2 + A3 * tau**3 + A4 * tau**4 + A5 * tau**5
    # the package integrates with atol 1e-12 in units of g sqrt(M/k) = 0.088 m/s, i.e.
    # 1e-13 m/s, against v ~ 1e-7 m/s here: 1e-5 covers both the series and the solver
    assert_close_pairs({"v(t) early slip": (tr.v, series)}, rtol=1e-5)


def test_friction_is_multivalued_in_velocity():
    """Fig 4 / Nasuno Fig 13: the friction force is a multivalued function of the sliding
    velocity (hysteresis) — at the same v it is larger while accelerating (little
    fluidization yet) than while decelerating."""
    V, k = 113.33e-6, 134.7
    c = gf.stick_slip_cycle(_paper(), gf.Apparatus(k=k, M=M, V=V))
    Ts, vmax = float(c.slip_duration), float(c.v_max)
    tau = np.linspace(0.0, 1.0, 4001)[1:-1] * Ts
    tr, _ = _first_slip(V, tau, k=k)
    v, F = np.asarray(tr.v), np.asarray(tr.F)
    i_peak = int(np.argmax(v))
    level = 0.5 * vmax
    up = np.interp(level, v[:i_peak], F[:i_peak])
    down = np.interp(level, v[i_peak:][::-1], F[i_peak:][::-1])
    # same b v on both branches, so the gap is F1 M g (exp(-(alpha t_up)^2) - exp(-(alpha
    # t_down)^2)) > 0: the rising branch is crossed when fluidization is still incomplete
    # (alpha t ~ 1 at v_max / 2 here), the falling one when it is complete
    t_up = np.interp(level, v[:i_peak], tau[:i_peak])
    gap = PAPER["F1"] * M * G * np.exp(-((PAPER["alpha"] * t_up) ** 2))
    assert up - down > 0.05 * PAPER["F1"] * M * G
    assert_close_pairs({"hysteresis gap at v_max/2": (up - down, gap)}, rtol=1e-3)
