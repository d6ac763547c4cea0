"""Critical drive speed V_c: where stick-slip gives way to steady sliding.

Every slip starts from the same state, so whether the plate re-sticks is decided by the
first velocity minimum of the slip, v_min(V): the plate re-sticks if v_min ≤ 0 and slides on
otherwise. V_c is the root of v_min(V) = 0. Near V_c the re-stick is a grazing event (the
minimum just touches zero), so V_c is not found by watching the sign of ẋ (which lands low)
but from the minimum itself: the sliding equation of motion is continued through ẋ < 0 (its
analytic continuation) and the minimum located as the upward zero of the acceleration.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ._checks import status_reported_checks
from ._compile import filter_jit
from ._diffeqsolve import diffeqsolve
from ._dimensionless import Dimensionless, to_dimensionless, velocity_scale
from ._exact import SolverOptions, _acceleration, _safe_apparatus, _safe_params, _slip_field
from ._params import Apparatus, FrictionParams, in_graph_valid


def _cond_extremum(t, y, args, **kwargs):
    d, sign = args
    return sign * _acceleration(t, y[0], y[1], d)


def _first_velocity_minimum(
    d: Dimensionless, rtol, atol, max_steps=4096, adjoint=diffrax.RecursiveCheckpointAdjoint()
):
    """Dimensionless (time, velocity) of the slip's first velocity minimum, and whether it
    was found; ``adjoint``: diffrax's (default its reverse-mode one)."""
    term = diffrax.ODETerm(_slip_field)
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    event = diffrax.Event(_cond_extremum, optx.Newton(rtol=1e-13, atol=1e-14), direction=False)
    horizon = 40.0 * jnp.pi + 10.0 / d.alpha
    y = jnp.stack([d.F_max, jnp.zeros_like(d.a)])
    t = jnp.zeros_like(d.a)
    ok = jnp.asarray(True)
    # First the velocity maximum (ẍ falls through 0), then the minimum (ẍ rises through 0).
    for sign in (1.0, -1.0):
        sol = diffeqsolve(
            term,
            diffrax.Dopri5(),
            t,
            horizon,
            None,
            y,
            args=(d, sign),
            stepsize_controller=controller,
            event=event,
            max_steps=max_steps,
            throw=False,
            adjoint=adjoint,
        )
        ok = ok & (sol.result == diffrax.RESULTS.event_occurred)
        t, y = sol.ts[-1], sol.ys[-1]
    return t, y[1], ok


def _with_drive(d: Dimensionless, a) -> Dimensionless:
    return eqx.tree_at(lambda x: x.a, d, a)


@filter_jit
def _critical(params, k, M, g, rtol, atol, iterations):
    apparatus = Apparatus(k=k, M=M, V=1.0, g=g)  # V is a placeholder for the scalings
    valid = in_graph_valid(params, apparatus)
    # Invalid points of a traced batch compute a safe stand-in (see granfric._exact._sanitise).
    params, apparatus = (
        jax.tree.map(lambda x, s: jnp.where(valid, x, s), tree, safe)
        for tree, safe in ((params, _safe_params()), (apparatus, _safe_apparatus()))
    )
    d = to_dimensionless(params, apparatus)  # its `a` is overwritten below
    # The bracketing iterations carry no derivative (see the Newton step below).
    d_fixed = jax.lax.stop_gradient(d)

    def vmin_fixed(log_a):
        return _first_velocity_minimum(_with_drive(d_fixed, jnp.exp(log_a)), rtol, atol)[1]

    # Each solve written here is traced and compiled on its own (the slip's two solves, each
    # with its event root-find), and they are most of the program: so the two ends of the
    # bracket share one vmapped call, and one forward-mode solve at the root gives all the
    # rest (below).
    # Bracket in log(a): the slowest drive always re-sticks; the fastest never does.
    lo = jnp.log(jnp.asarray(1e-6) * d.F1 + 1e-12)
    hi = jnp.log(jnp.asarray(10.0) * (d.F0 + d.F1) + 1.0)
    f_lo, f_hi = jax.vmap(vmin_fixed)(jnp.stack([lo, hi]))
    bracketed = (f_lo < 0) & (f_hi > 0)

    def illinois(_, state):
        lo, hi, f_lo, f_hi, side = state
        # Regula falsi with the Illinois modification: superlinear, never leaves the bracket.
        mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        mid = jnp.clip(mid, lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
        f_mid = vmin_fixed(mid)
        left = f_mid < 0
        lo, f_lo = jnp.where(left, mid, lo), jnp.where(left, f_mid, f_lo)
        hi, f_hi = jnp.where(left, hi, mid), jnp.where(left, f_hi, f_mid)
        f_hi = jnp.where(left & (side == 1), 0.5 * f_hi, f_hi)
        f_lo = jnp.where(~left & (side == -1), 0.5 * f_lo, f_lo)
        side = jnp.where(left, 1, -1)
        return lo, hi, f_lo, f_hi, side

    state = jax.lax.stop_gradient((lo, hi, f_lo, f_hi, jnp.asarray(0)))
    lo, hi, f_lo, f_hi, _ = jax.lax.fori_loop(0, iterations, illinois, state)
    root = jax.lax.stop_gradient(jnp.where(jnp.abs(f_lo) < jnp.abs(f_hi), lo, hi))

    # At the root, one solve in forward mode (diffrax.ForwardMode, 6 tangents; its program
    # is a fraction of a reverse-mode one, whose while loops are checkpointed) gives v_min,
    # its derivatives in log a and in the dimensionless law, and whether the minimum was
    # found. One Newton step from the root then carries the implicit-function derivative
    # dV_c/dθ = −(∂v_min/∂θ)/(∂v_min/∂V): v_min enters it as its first-order expansion in
    # the law, equal to it in value, with the solve's derivatives as its own.
    law = jnp.stack([d.b, d.alpha, d.F0, d.F1, d.n])

    def at(x):
        dd = Dimensionless(a=jnp.exp(x[0]), b=x[1], alpha=x[2], F0=x[3], F1=x[4], n=x[5])
        _, v, found = _first_velocity_minimum(dd, rtol, atol, adjoint=diffrax.ForwardMode())
        return v, (v, found)

    x_root = jnp.concatenate([root[None], jax.lax.stop_gradient(law)])
    dv, (v_root, found) = jax.jacfwd(at, has_aux=True)(x_root)
    dv, v_root = jax.lax.stop_gradient((dv, v_root))
    v_first_order = v_root + dv[1:] @ (law - jax.lax.stop_gradient(law))
    log_a = root - v_first_order / dv[0]
    a_c = jnp.exp(log_a)
    # The check that the minimum was found is this solve's, at the root: the Newton step
    # moves log V from there by |v_min/slope|, which the bracketing has brought to rounding.
    good = valid & bracketed & found
    return jnp.where(good, a_c * velocity_scale(apparatus), jnp.nan)


def critical_velocity(
    params: FrictionParams,
    k,
    M,
    g=9.81,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    iterations: int = 40,
) -> jax.Array:
    """Critical drive speed V_c (m/s) above which the plate slides steadily.

    V_c is the root of v_min(V) = 0, v_min the first velocity minimum of a slip (module
    docstring), found by the Illinois regula falsi in log V and polished by one Newton step
    that makes V_c differentiable in ``params``, ``k``, ``M`` and ``g`` (implicit function
    theorem). Below V_c the limit cycle is stick-slip (or oscillatory stick-slip); above it
    the first slip never ends.

    Args:
        params: friction law.
        k: spring constant, N/m.  M: plate mass, kg.  g: gravity, m/s².
        rtol, atol: solver tolerances (dimensionless).
        iterations: regula-falsi iterations.

    Returns:
        V_c in m/s; NaN for invalid inputs inside a traced batch, or if no bracket was found.

    Raises:
        ValueError: a concrete ``k``, ``M`` or ``g`` that is not finite and > 0.

    Example:
        >>> import granfric as gf
        >>> round(float(gf.critical_velocity(gf.FrictionParams.paper(), k=1077.0, M=0.0109)), 6)
        0.010462
    """
    k, M, g = (jnp.asarray(x, dtype=float) for x in (k, M, g))
    Apparatus(k=k, M=M, V=1.0, g=g)  # a concrete invalid k, M or g: ValueError naming it
    # As arrays the tolerances are traced, not static: every tolerance shares one program.
    tolerances = SolverOptions(rtol=rtol, atol=atol)  # a bad tolerance: ValueError naming it
    with status_reported_checks():  # a failed solve gives NaN, as documented
        return _critical(params, k, M, g, tolerances.rtol, tolerances.atol, iterations)
