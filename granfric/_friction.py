"""The friction law: degree of fluidization θ(τ) and dynamic friction F_d."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._params import Apparatus, FrictionParams


def avrami_exponent_term(tau, alpha, n):
    """(α τ)^n for τ >= 0 (0 for τ <= 0), written so its derivatives stay finite at τ = 0.

    Computed as exp(n log(α τ)), within a few ulp of the power: XLA:CPU turns a float64
    power with an array exponent into one scalar libm ``pow`` call per element, and this term
    is evaluated at every solver stage, so ``x ** n`` cost a sweep about 15 % of its time.
    """
    positive = tau > 0
    tau_safe = jnp.where(positive, tau, 1.0)
    return jnp.where(positive, jnp.exp(n * jnp.log(alpha * tau_safe)), 0.0)


def fluidization(tau, alpha, n=2.0) -> jax.Array:
    """Degree of fluidization θ(τ) = 1 − exp(−(α τ)^n).

    The fluidized area fraction of a 2-D nucleation-and-growth process from latent nuclei
    with constant front speed (Avrami–Kolmogorov), τ the time since the slip began.

    Args:
        tau: time since the slip began, s (θ = 0 for τ <= 0).
        alpha: fluidization rate α, 1/s.
        n: Avrami exponent (2 in the paper).

    Returns:
        θ, between 0 and 1.

    References:
        Furukawa & Hayakawa, Eq. (1) and the text after it.
    """
    return -jnp.expm1(-avrami_exponent_term(tau, alpha, n))


def dynamic_friction(params: FrictionParams, apparatus: Apparatus, tau, velocity) -> jax.Array:
    """Sliding friction F_d = M g [F0 + F1 (1 − θ(τ))] + b ẋ, in N.

    Args:
        params: the friction law.
        apparatus: provides the plate weight M g.
        tau: time since the slip began, s.
        velocity: plate velocity ẋ, m/s.

    References:
        Furukawa & Hayakawa, Eq. (3).
    """
    weight = apparatus.M * apparatus.g
    unfluidized = jnp.exp(-avrami_exponent_term(tau, params.alpha, params.n))
    return weight * (params.F0 + params.F1 * unfluidized) + params.b * velocity
