"""The paper's dimensionless variables, behind explicit conversions.

Furukawa & Hayakawa scale time by √(M/k), length by M g / k and force by M g:

    t̃ = √(k/M) t,   x̃ = (k / M g) x,   F̃ = F / (M g),
    a = (V / g) √(k/M),   b̃ = b / √(M k),   α̃ = α √(M/k),

so that the equation of motion reads  x̃'' = a t̃ − x̃ − F̃  (their Eq. (5)). The solvers
integrate in these variables (all of order one, which keeps tolerances meaningful) and
convert back to SI at the boundary.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._params import Apparatus, FrictionParams


class Dimensionless(eqx.Module):
    """The paper's dimensionless parameters (its Eqs. (5)–(6)).

    Attributes:
        a: dimensionless drive speed (V/g)√(k/M).
        b: b/√(M k).
        alpha: α√(M/k).
        F0, F1: friction levels in units of M g (unchanged).
        n: Avrami exponent (unchanged).
    """

    a: jax.Array
    b: jax.Array
    alpha: jax.Array
    F0: jax.Array
    F1: jax.Array
    n: jax.Array

    @property
    def F_max(self) -> jax.Array:
        return self.F0 + self.F1


def time_scale(apparatus: Apparatus) -> jax.Array:
    """The paper's time unit √(M/k), in s."""
    return jnp.sqrt(apparatus.M / apparatus.k)


def length_scale(apparatus: Apparatus) -> jax.Array:
    """The paper's length unit M g / k, in m."""
    return apparatus.M * apparatus.g / apparatus.k


def velocity_scale(apparatus: Apparatus) -> jax.Array:
    """Length unit over time unit, g √(M/k), in m/s."""
    return apparatus.g * jnp.sqrt(apparatus.M / apparatus.k)


def force_scale(apparatus: Apparatus) -> jax.Array:
    """The plate weight M g, in N."""
    return apparatus.M * apparatus.g


def to_dimensionless(params: FrictionParams, apparatus: Apparatus) -> Dimensionless:
    """Convert SI parameters to the paper's dimensionless ones.

    Example:
        >>> import granfric as gf
        >>> d = gf.to_dimensionless(gf.FrictionParams.paper(), gf.Apparatus.paper_fig2())
        >>> round(float(d.alpha), 4), round(float(d.b), 4)
        (1.3219, 0.3235)
    """
    t0 = time_scale(apparatus)
    return Dimensionless(
        a=apparatus.V / velocity_scale(apparatus),
        b=params.b * t0 / apparatus.M,
        alpha=params.alpha * t0,
        F0=params.F0,
        F1=params.F1,
        n=params.n,
    )


def from_dimensionless(
    dimensionless: Dimensionless, k: float, M: float, g: float = 9.81
) -> tuple[FrictionParams, Apparatus]:
    """Recover SI parameters from dimensionless ones, given the spring constant and plate mass."""
    apparatus_unit = Apparatus(k=k, M=M, V=1.0, g=g)
    t0 = time_scale(apparatus_unit)
    params = FrictionParams(
        alpha=dimensionless.alpha / t0,
        b=dimensionless.b * M / t0,
        F0=dimensionless.F0,
        F1=dimensionless.F1,
        n=dimensionless.n,
    )
    apparatus = Apparatus(k=k, M=M, V=dimensionless.a * velocity_scale(apparatus_unit), g=g)
    return params, apparatus
