"""Energy balance of the exact solver over a slip.

The plate is at rest at slip onset and at re-stick, so M v v' = (k dx - F) v integrates to
int k dx v dt = int F v dt over the slip; while stuck v = 0 and nothing is exchanged, so
the same holds over a whole cycle. The integrals are computed here, by Gauss-Legendre
quadrature on samples of ``gf.simulate_exact``; F from the model formula and from tr.F.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_close_pairs

import granfric as gf

G = 9.81

CASES = {
    "fig2": (
        dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0),
        dict(k=134.7, M=0.0109, V=113.33e-6),
    ),
    "fig5b-oscillatory": (
        dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0),
        dict(k=1077.0, M=0.0109, V=5.67e-3),
    ),
    "alpha60-n1.5": (dict(alpha=60.0, b=0.1, F0=0.5, F1=0.3, n=1.5), dict(k=500.0, M=0.02, V=5e-5)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_energy_balance_over_second_slip(name):
    p, app = CASES[name]
    params, apparatus = gf.FrictionParams(**p), gf.Apparatus(**app)
    c = gf.stick_slip_cycle(params, apparatus)
    assert int(c.status) == 0 and c.regime in ("stick-slip", "oscillatory")
    k, M, V = app["k"], app["M"], app["V"]
    Fmax = (p["F0"] + p["F1"]) * M * G
    t_onset = Fmax / (k * V) + float(c.period)  # the second slip
    Ts = float(c.slip_duration)

    # Gauss-Legendre on [onset, onset + Ts]: the integrands are smooth inside the slip
    nodes, weights = np.polynomial.legendre.leggauss(160)
    tau = 0.5 * Ts * (nodes + 1.0)
    w = 0.5 * Ts * weights
    tr = gf.simulate_exact(params, apparatus, t_onset + tau)
    dx, v, F_pkg = (np.asarray(a) for a in (tr.dx, tr.v, tr.F))
    F_model = M * G * (p["F0"] + p["F1"] * np.exp(-((p["alpha"] * tau) ** p["n"]))) + p["b"] * v

    spring_work = np.sum(w * k * dx * v)
    dissipation = np.sum(w * F_model * v)
    assert dissipation > 0
    assert np.all(v > 0), "sampled outside the slip"
    assert_close_pairs(
        {
            "spring work vs friction dissipation (model F)": (spring_work, dissipation),
            "friction dissipation with tr.F": (np.sum(w * F_pkg * v), dissipation),
            "tr.F vs model formula": (F_pkg, F_model),
        },
        rtol={
            "spring work vs friction dissipation (model F)": 1e-6,
            "friction dissipation with tr.F": 1e-10,
            "tr.F vs model formula": 1e-10,
        },
        context=name,
    )
    # and the plate is at rest at both ends (kinetic energy zero)
    ends = gf.simulate_exact(params, apparatus, np.array([t_onset, t_onset + Ts]))
    assert_close_pairs(
        {"v at onset and re-stick": (ends.v, np.zeros(2))},
        rtol=0.0,
        atol=1e-9 * float(c.v_max),
        context=name,
    )
