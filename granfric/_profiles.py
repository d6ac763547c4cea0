"""Slip velocity profile and friction–velocity loop of the limit cycle (exact solver)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._exact import simulate_exact
from ._friction import avrami_exponent_term
from ._params import Apparatus, FrictionParams


def first_slip_onset(params: FrictionParams, apparatus: Apparatus) -> jax.Array:
    """Time of the first slip onset from a relaxed spring, F_max/(k V), in s."""
    return (params.F0 + params.F1) * apparatus.M * apparatus.g / (apparatus.k * apparatus.V)


def slip_velocity_profile(params: FrictionParams, apparatus: Apparatus, tau, **solver_kwargs):
    """Plate velocity ẋ(τ) during a slip, τ the time since the slip began (s).

    The velocity is zero before onset and after re-stick (within the limit cycle, for τ up
    to one period). Experimentally this profile hardly depends on the drive speed V
    (Nasuno et al. Fig 11; the paper's Fig 3).

    Args:
        params, apparatus: the model.
        tau: array of times since slip onset, s.
        **solver_kwargs: passed to :func:`simulate_exact`.

    Returns:
        ẋ(τ), m/s.
    """
    tau = jnp.atleast_1d(jnp.asarray(tau, dtype=float))
    onset = first_slip_onset(params, apparatus)
    traj = simulate_exact(params, apparatus, onset + jnp.maximum(tau, 0.0), **solver_kwargs)
    return jnp.where(tau >= 0, traj.v, 0.0)


class FrictionLoop(eqx.Module):
    """One cycle of friction against velocity (the paper's Fig 4).

    Attributes:
        v_slip, F_slip: plate velocity (m/s) and friction over weight F/(M g) along the slip,
            from onset to re-stick; the last point is the slip's end seen from the slip
            side, v = 0 and F = F0 + F1 exp(−(α τ_s)^n) (the force then drops to the
            re-stick value, the first of ``F_stick``).
        F_stick: friction over weight along the stick branch (velocity zero), from the
            re-stick value up to F_max/(M g).
        tau: time since onset of each slip-branch point, s.
    """

    v_slip: jax.Array
    F_slip: jax.Array
    F_stick: jax.Array
    tau: jax.Array


def friction_velocity_loop(
    params: FrictionParams, apparatus: Apparatus, cycle, num: int = 400, **solver_kwargs
) -> FrictionLoop:
    """Friction–velocity loop F/(M g) against ẋ over one stick-slip cycle.

    Args:
        params, apparatus: the model.
        cycle: the :class:`Cycle` of ``stick_slip_cycle(params, apparatus)`` (its slip
            duration sets the sampling).
        num: number of points on each branch.

    Returns:
        A :class:`FrictionLoop`.
    """
    frac = jnp.linspace(0.0, 1.0, num)
    tau = cycle.slip_duration * frac
    onset = first_slip_onset(params, apparatus)
    traj = simulate_exact(params, apparatus, onset + tau, **solver_kwargs)
    weight = apparatus.M * apparatus.g
    restick_force = apparatus.k * traj.dx[-1] / weight
    F_stick = restick_force + (params.F0 + params.F1 - restick_force) * frac
    v_slip, F_slip = slip_branch_end(params, cycle.slip_duration, traj.v, traj.F / weight)
    return FrictionLoop(v_slip=v_slip, F_slip=F_slip, F_stick=F_stick, tau=tau)


def slip_branch_end(params: FrictionParams, slip_duration, v, F):
    """(v, F/(M g)) of a slip branch sampled up to τ = τ_s, its last sample replaced by the
    slip-side limit v = 0, F = F0 + F1 exp(−(α τ_s)^n).

    At τ = τ_s itself the force jumps from that value to the re-stick force, and which of the
    two a trajectory evaluated there returns hangs on the last bit of the located event time:
    different rounding (another CPU, another release) gives the other side, a change of
    ~0.1 M g in one point. The limit makes the branch's end the same everywhere.
    """
    tail = params.F0 + params.F1 * jnp.exp(
        -avrami_exponent_term(slip_duration, params.alpha, params.n)
    )
    v = v.at[..., -1].set(0.0)
    F = F.at[..., -1].set(tail)
    return v, F
