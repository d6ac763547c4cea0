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


# V_c agrees with a bisection on the reference to ~1e-9 relative; the bracket is 10x that.
BRACKET = 1e-8


@pytest.mark.parametrize("p, k", CASES)
def test_vc_brackets_the_reference_transition_to_1e_8(p, k):
    Vc = _vc(p, k)
    below = reference_cycle(**p, k=k, M=M, V=Vc * (1 - BRACKET), **FINE)
    above = reference_cycle(**p, k=k, M=M, V=Vc * (1 + BRACKET), **FINE)
    assert below["regime"] == "stick-slip", (k, Vc)
    assert above["regime"] == "steady-sliding", (k, Vc)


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
    alpha, b, F1, n, k, mass, g = theta
    params = gf.FrictionParams(alpha=alpha, b=b, F0=0.44, F1=F1, n=n)
    return gf.critical_velocity(params, k, mass, g)


# One compiled program gives the gradient and the values the central differences take.
_vc_and_grad = jax.jit(jax.value_and_grad(_vc_of))
GRAD_NAMES = ("alpha", "b", "F1", "n", "k", "M", "g")
# About 10x the worst relative difference measured against a central difference, step 1e-5
# (2e-7, in n; dV_c/dg is exact: V_c is proportional to g).
GRAD_RTOL = 2e-6


def test_gradient_matches_central_differences():
    theta = jnp.array([146.99, 0.392, 0.22, 2.0, 1077.0, M, 9.81])
    grad = np.asarray(_vc_and_grad(theta)[1])
    assert np.all(np.isfinite(grad))
    for i, name in enumerate(GRAD_NAMES):
        h = 1e-5 * float(theta[i])
        step = jnp.zeros(len(theta)).at[i].set(h)
        up, down = (float(_vc_and_grad(theta + sign * step)[0]) for sign in (1, -1))
        fd = (up - down) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=GRAD_RTOL), name


@pytest.mark.parametrize("field, value", [("k", -5.0), ("M", 0.0), ("g", float("nan"))])
def test_invalid_concrete_input_is_an_error_naming_it(field, value):
    args = dict(k=1077.0, M=M, g=9.81) | {field: value}
    with pytest.raises(ValueError, match=rf"Apparatus\.{field} = {value!r}"):
        gf.critical_velocity(gf.FrictionParams.paper(), **args)


def test_vmap_flags_an_invalid_point_and_keeps_the_valid_one():
    ks = jnp.array([1077.0, -5.0])
    params = gf.FrictionParams.paper()

    def total(ks):
        vc = jax.vmap(lambda k: gf.critical_velocity(params, k, M))(ks)
        return jnp.nansum(vc), vc

    # The batch's values and reverse mode through it, from one compiled program.
    (_, vc), dk = jax.jit(jax.value_and_grad(total, has_aux=True))(ks)
    vc, dk = np.asarray(vc), np.asarray(dk)
    assert np.isnan(vc[1])
    assert vc[0] == pytest.approx(_vc(PAPER, 1077.0), rel=1e-12)
    # ... and reverse mode through that batch is the valid point's derivative, not NaN.
    assert np.isfinite(dk[0]) and dk[0] != 0 and dk[1] == 0
