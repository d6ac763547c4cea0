"""The exactly solvable limit F1 = 0, b = 0 (docs/transition.md): both solvers against the
closed form."""

from __future__ import annotations

import math

from helpers import assert_close_pairs
from reference import reference_cycle

import granfric as gf


def _undamped_unweakened_cycle(F0, k, M, V, g=9.81):
    """F1 = 0, b = 0, solved by hand (docs/transition.md): from rest at k δx = F0 M g the slip
    obeys M ẍ = k δx − F0 M g, so ẋ = V (1 − cos ω0 t) and δx = F0 M g/k + (V/ω0) sin ω0 t.
    The plate comes to rest tangentially at ω0 t = 2π, with the spring at F_max again: the
    next slip starts at once. A cycle without a stick, not steady sliding (ẋ never tends
    to V)."""
    w0 = math.sqrt(k / M)
    return {
        "period": 2 * math.pi / w0,
        "slip_duration": 2 * math.pi / w0,
        "stick_duration": 0.0,
        "amplitude": 2 * V / w0,
        "dx_max": F0 * M * g / k + V / w0,
        "dx_min": F0 * M * g / k - V / w0,
        "v_max": 2 * V,
    }


def test_no_weakening_no_damping_is_the_exactly_solvable_cycle_without_stick():
    p, app = dict(alpha=146.99, b=0.0, F0=0.44, F1=0.0, n=2.0), dict(k=134.7, M=0.0109, V=1e-4)
    want = _undamped_unweakened_cycle(p["F0"], **app)
    T = want["period"]
    c = gf.stick_slip_cycle(gf.FrictionParams(**p), gf.Apparatus(**app))
    assert int(c.status) == 0 and c.regime == "oscillatory", c.regime
    # measured: period 6.7e-10, amplitude 4.2e-9, v_max 1.6e-9, dx 1e-11; stick exactly 0
    assert_close_pairs(
        {key: (getattr(c, key), want[key]) for key in want},
        rtol={"period": 7e-9, "slip_duration": 7e-9, "stick_duration": 0.0, "amplitude": 4e-8,
              "dx_max": 1e-10, "dx_min": 1e-10, "v_max": 2e-8},
        context="granfric",
    )  # fmt: skip
    ref = reference_cycle(**p, **app)
    assert ref["regime"] == "stick-slip"  # the reference's label for any re-sticking cycle
    # measured: period 2e-13, v_max 8e-13, amplitude 1.3e-12; the tangential re-stick is
    # located to 2e-7 T, which splits the period between slip and a ~1e-8 s "stick"
    assert_close_pairs(
        {key: (ref[key], want[key]) for key in want},
        rtol={"period": 2e-12, "slip_duration": 2e-6, "stick_duration": 0.0, "amplitude": 1.3e-11,
              "dx_max": 1e-12, "dx_min": 1e-12, "v_max": 8e-12},
        atol={"stick_duration": 2e-6 * T},
        context="reference",
    )  # fmt: skip
