"""The model's transition: stable steady sliding, a finite jump at V_c, hysteresis."""

import numpy as np
import pytest
import scipy.integrate
from reference import reference_cycle

import granfric as gf

P = gf.FrictionParams.paper()
PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
M = 0.0109
G = 9.81


@pytest.mark.parametrize("k, b", [(134.7, 0.392), (1077.0, 0.392), (1077.0, 5.0)])
def test_steady_sliding_eigenvalues_are_those_of_the_linearised_motion(k, b):
    params = gf.FrictionParams(alpha=146.99, b=b, F0=0.44, F1=0.22)
    stab = gf.steady_sliding_stability(params, gf.Apparatus(k=k, M=M, V=1e-3))
    # State (u, u̇), u = ẋ − V: d/dt (u, u̇) = J (u, u̇) with M ü = −k u − b u̇.
    jacobian = np.array([[0.0, 1.0], [-k / M, -b / M]])
    want = np.sort_complex(np.linalg.eigvals(jacobian))
    np.testing.assert_allclose(np.sort_complex(stab.eigenvalues), want, rtol=1e-12)
    assert stab.stable


def test_steady_sliding_is_marginal_without_viscous_friction():
    params = gf.FrictionParams(alpha=146.99, b=0.0, F0=0.44, F1=0.22)
    stab = gf.steady_sliding_stability(params, gf.Apparatus(k=1077.0, M=M, V=1e-3))
    np.testing.assert_allclose(stab.eigenvalues.real, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(stab.eigenvalues.imag), np.sqrt(1077.0 / M), rtol=1e-12)
    assert not stab.stable and stab.overshoot == pytest.approx(1.0)


@pytest.mark.parametrize("k", [134.7, 1077.0])
def test_the_amplitude_jumps_at_vc_and_the_reference_agrees(k):
    s = gf.transition_summary(P, k, M)
    # A continuous transition would shrink the cycle to nothing at V_c; here it ends at more
    # than the slow-driving amplitude (inertia overshoot).
    assert s.amplitude_at_Vc > 0.5 * s.amplitude_slow > 0
    ref = reference_cycle(**PAPER, k=k, M=M, V=s.Vc * (1 - 1e-6), max_step=0.02)
    assert ref["regime"] == "stick-slip"
    assert s.amplitude_at_Vc == pytest.approx(ref["amplitude"], rel=1e-6)
    assert s.period_at_Vc == pytest.approx(ref["period"], rel=1e-6)
    ref_above = reference_cycle(**PAPER, k=k, M=M, V=s.Vc * (1 + 1e-3), max_step=0.02)
    assert ref_above["regime"] == "steady-sliding"


def _min_velocity_after_step(k, V1, V2):
    """Smallest ẋ after the drive steps V1 → V2 from steady sliding (scipy, full friction).

    Integrates M ẍ = k δx − M g [F0 + F1 exp(−(α τ)^n)] − b ẋ, δ̇x = V2 − ẋ, starting at
    steady sliding at V1 (ẋ = V1, k δx = F0 M g + b V1) long after the slip began, over
    two damped periods; the friction law is written out here, not taken from granfric.
    """
    alpha, b, F0, F1, n = (PAPER[key] for key in ("alpha", "b", "F0", "F1", "n"))
    tau0 = 1.0  # s: (α τ)^n ≈ 2e4, fluidization saturated

    def rhs(t, y):
        dx, v = y
        friction = M * G * (F0 + F1 * np.exp(-((alpha * (tau0 + t)) ** n))) + b * v
        return [V2 - v, (k * dx - friction) / M]

    y0 = [(F0 * M * G + b * V1) / k, V1]
    period = 2 * np.pi / np.sqrt(k / M)
    sol = scipy.integrate.solve_ivp(
        rhs, (0, 2 * period), y0, method="DOP853", rtol=1e-12, atol=1e-15, dense_output=True
    )
    t = np.linspace(0, 2 * period, 20001)
    return sol.sol(t)[1].min()


@pytest.mark.parametrize("k", [134.7, 1077.0])
def test_undershoot_after_a_drive_step_matches_a_direct_integration(k):
    overshoot = gf.steady_sliding_stability(P, gf.Apparatus(k=k, M=M, V=1e-3)).overshoot
    V1, V2 = 8e-3, 5e-3
    want = _min_velocity_after_step(k, V1, V2)
    assert V2 - (V1 - V2) * overshoot == pytest.approx(want, rel=1e-6, abs=1e-12)


def test_up_and_down_sweeps_and_the_hysteresis_window():
    k = 1077.0
    Vc = float(gf.critical_velocity(P, k, M))
    V_up = np.array([1e-3, 3e-3, 6e-3, 9e-3, 0.99 * Vc, 1.01 * Vc, 15e-3])
    up = gf.drive_speed_sweep(P, k, M, V_up, start="stick-slip")
    np.testing.assert_array_equal(up.sliding, V_up >= Vc)
    assert np.all(np.isfinite(up.amplitude[V_up < Vc])) and np.all(np.isnan(up.period[V_up > Vc]))

    # Down from steady sliding in steps of 1 mm/s: each undershoot stays above zero (the
    # plate would need a step larger than V2 / overshoot), so it slides far below V_c.
    V_down = np.arange(15e-3, 0.5e-3, -1e-3)
    down = gf.drive_speed_sweep(P, k, M, V_down, start="steady-sliding")
    assert down.sliding.all()
    window = gf.hysteresis_window(up, down)
    assert window is not None
    low, high = window
    # The states differ at every speed of either sweep below V_c: 1 mm/s up to 0.99 V_c.
    assert low == pytest.approx(1e-3, rel=1e-9) and high == pytest.approx(0.99 * Vc, rel=1e-9)

    # One large step (15 → 5 mm/s) undershoots through zero: the plate re-sticks and
    # stick-slips; the direct integration agrees that the velocity reaches zero.
    jump = gf.drive_speed_sweep(P, k, M, [15e-3, 5e-3], start="steady-sliding")
    np.testing.assert_array_equal(jump.sliding, [True, False])
    assert _min_velocity_after_step(k, 15e-3, 5e-3) < 0
    assert _min_velocity_after_step(k, 6e-3, 5e-3) > 0  # a 1 mm/s step does not
