"""V_c against the independent reference solver, and dV_c/dθ against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import reference_cycle

import granfric as gf

M = 0.0109
PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
OTHER = dict(alpha=90.0, b=0.25, F0=0.30, F1=0.30, n=2.5)  # not the paper's values
CASES = [
    pytest.param(PAPER, 134.7, id="paper-k134.7"),
    pytest.param(PAPER, 1077.0, id="paper-k1077"),
    pytest.param(OTHER, 500.0, id="other-k500"),
]
# Fine reference steps (dimensionless time; a slip lasts ~3-10 units), so a grazing re-stick
# is resolved by the step ends as well as by the reference's velocity-minimum test.
FINE = dict(max_step=0.02)


def _vc(p, k):
    return float(gf.critical_velocity(gf.FrictionParams(**p), k, M))


@pytest.mark.parametrize("p, k", CASES)
def test_vc_brackets_the_reference_transition_to_0_1_percent(p, k):
    Vc = _vc(p, k)
    below = reference_cycle(**p, k=k, M=M, V=Vc * (1 - 1e-3), **FINE)
    above = reference_cycle(**p, k=k, M=M, V=Vc * (1 + 1e-3), **FINE)
    assert below["regime"] == "stick-slip", (k, Vc)
    assert above["regime"] == "steady-sliding", (k, Vc)


def test_paper_vc_matches_the_reference_bisection():
    # The reference author's bisection with tests/reference.py: 10.4619 mm/s.
    assert _vc(PAPER, 1077.0) == pytest.approx(10.4619e-3, rel=1e-5)


@pytest.mark.parametrize("k", [134.7, 1077.0])
def test_a_sign_check_of_the_velocity_lands_low(k):
    # Just below V_c the velocity dips below zero for less than a solver step: watching the
    # sign of ẋ at step ends misses the re-stick and calls it steady sliding, so a bisection
    # on that test finds a V_c that is too low. The grazing-aware reference gets it right.
    # (With DOP853's own steps the sign check goes wrong from ~1e-4 below V_c for k = 1077
    # and ~3e-5 for k = 134.7, and not monotonically in V; 1e-5 is wrong for both.)
    Vc = _vc(PAPER, k)
    V = Vc * (1 - 1e-5)
    assert reference_cycle(**PAPER, k=k, M=M, V=V, **FINE)["regime"] == "stick-slip"
    sign_check = reference_cycle(**PAPER, k=k, M=M, V=V, detect_grazing=False)
    assert sign_check["regime"] == "steady-sliding"


def _vc_of(theta):
    alpha, b, F1, k, mass = theta
    params = gf.FrictionParams(alpha=alpha, b=b, F0=0.44, F1=F1, n=2.0)
    return gf.critical_velocity(params, k, mass)


def test_gradient_matches_central_differences():
    names = ("alpha", "b", "F1", "k", "M")
    theta = jnp.array([146.99, 0.392, 0.22, 1077.0, M])
    grad = np.asarray(jax.grad(_vc_of)(theta))
    for i, name in enumerate(names):
        h = 1e-5 * float(theta[i])
        step = jnp.zeros(5).at[i].set(h)
        fd = (float(_vc_of(theta + step)) - float(_vc_of(theta - step))) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-3), name

    assert np.all(np.isfinite(grad))
