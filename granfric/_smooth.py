"""The smoothed model: one continuous ODE, no events.

State, in the paper's dimensionless variables (see ``_dimensionless``): deflection s = δx̃,
velocity v = ẋ̃ and the fluidization clock τ. With P ∈ [0, 1] the degree of sliding,

    s' = a − v
    v' = P (s − F̃_d(τ, v)) − (1 − P) v / t_c
    τ' = P − (1 − P) τ / t_c

where F̃_d = F̃0 + F̃1 exp(−(α̃ τ)^n) + b̃ v is the paper's dynamic friction. While sliding
(P = 1) this is exactly the paper's equation of motion with the clock running; while stuck
(P = 0) the velocity and the clock relax to zero with time constant t_c — the plate is held
(the static friction k δx + M v/t_c balances the spring) and the clock is reset for the next
slip. P switches smoothly:

    P = 1 − (1 − P_F)(1 − P_v),
    P_F = σ((s − F̃_max)/w_F),  P_v = σ((v − η)/w_v),  σ the logistic function,

so the plate slides when the spring force exceeds F_max (slip onset) *or* while it is moving
faster than η (which keeps a slip alive after the spring force has dropped below F_max); it
re-sticks when the velocity falls through η. One dimensionless smoothing scale ε sets

    w_F = ε a F̃_max / (a + F̃_max)  (≈ ε a for slow driving),   w_v = ε a,   η = 30 w_v,

so the onset switch is crossed in a time ≈ ε (in units of √(M/k)) whatever the drive speed,
and the re-stick band is a fixed small fraction of the drive speed; the model converges to
the exact stick-slip dynamics as ε → 0. The relaxation time is
t_c = r F̃_max / a, a fraction r (default 10⁻²) of the time the drive takes to load the spring
to F_max: short against every stick, so the clock is reset to exp(−1/r)-precision, and long
against the velocity band, so the stuck state is not stiff.

Stiffness, deliberately avoided: the stuck state's only fast mode has rate 1/t_c, of order
10³ a / F̃_max (dimensionless) — not stiff against the slip dynamics for the paper's cases —
and the switching band, though sharp, is crossed in a few solver steps. So an explicit
adaptive solver (Tsit5) is used rather than an implicit one; ``solver=`` accepts any diffrax
solver (``diffrax.Kvaerno5()`` works too, and is measured in ``benchmarks/``).

Spurious creep (regularised friction creeps instead of sticking) is bounded: after re-stick
v decays from η with time constant t_c, so the creep per stick is about η t_c = 30 ε r F̃_max
(in units of M g/k); measured, 2–3·10⁻⁵ of the slip distance at the defaults
(docs/smoothing.md), against a requirement of 10⁻³.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from ._checks import status_reported_checks
from ._compile import filter_jit
from ._diffeqsolve import diffeqsolve
from ._dimensionless import (
    Dimensionless,
    force_scale,
    length_scale,
    time_scale,
    velocity_scale,
)
from ._exact import _bucketed, _sanitise, _unpadded
from ._friction import avrami_exponent_term
from ._params import Apparatus, FrictionParams, _as_option_array, _check_field
from ._results import (
    INVALID_INPUT,
    OK,
    OSCILLATORY,
    OSCILLATORY_STICK_FRACTION,
    STEADY_SLIDING,
    STICK_SLIP,
    UNDETERMINED,
    Cycle,
    Trajectory,
)

#: Default smoothing scale ε (see the module docstring and docs/smoothing.md).
DEFAULT_SMOOTHING = 1e-4
#: Default stuck-state relaxation time, as a fraction of the loading time F_max/(k V).
DEFAULT_RELAXATION = 1e-2
#: η / w_v: the re-stick velocity threshold in units of the velocity width.
_ETA_OVER_WIDTH = 30.0


class _Scales(eqx.Module):
    w_F: jax.Array
    w_v: jax.Array
    eta: jax.Array
    t_c: jax.Array


def _scales(d: Dimensionless, smoothing, relaxation) -> _Scales:
    w_v = smoothing * d.a
    return _Scales(
        w_F=smoothing * d.a * d.F_max / (d.a + d.F_max),
        w_v=w_v,
        eta=_ETA_OVER_WIDTH * w_v,
        t_c=relaxation * d.F_max / d.a,
    )


def _sliding_degree(s, v, d: Dimensionless, sc: _Scales):
    p_force = jax.nn.sigmoid((s - d.F_max) / sc.w_F)
    p_velocity = jax.nn.sigmoid((v - sc.eta) / sc.w_v)
    return 1.0 - (1.0 - p_force) * (1.0 - p_velocity)


def _field_parts(t, y, d: Dimensionless, sc: _Scales):
    s, v, tau = y[0], y[1], y[2]
    P = _sliding_degree(s, v, d, sc)
    slip_friction = d.F0 + d.F1 * jnp.exp(-avrami_exponent_term(tau, d.alpha, d.n)) + d.b * v
    dv = P * (s - slip_friction) - (1.0 - P) * v / sc.t_c
    dtau = P - (1.0 - P) * tau / sc.t_c
    return jnp.stack([d.a - v, dv, dtau]), s - dv


def _field(t, y, args):
    d, sc = args
    return _field_parts(t, y, d, sc)[0]


def _default_t_end(d: Dimensionless, n_cycles):
    """Time for the first loading plus ``n_cycles`` cycles, from a generous period estimate."""
    period_estimate = (2.0 * d.F1 + 2.0 * d.b * d.a) / d.a + 2.0 * jnp.pi
    return d.F_max / d.a + (n_cycles + 0.5) * period_estimate


def _controller(rtol, atol, d):
    # dtmax keeps a step from jumping from deep in a stick straight over the slip onset.
    return diffrax.PIDController(rtol=rtol, atol=atol, dtmax=0.02 * d.F_max / d.a)


class SmoothOptions(eqx.Module):
    # Arrays, not Python floats: ``eqx.filter_jit`` would treat a float as static and
    # compile the solver again for every smoothing scale or tolerance (a convergence study,
    # a fit with another ε); as arrays, they all share one compiled program.
    smoothing: jax.Array = eqx.field(converter=_as_option_array)
    relaxation: jax.Array = eqx.field(converter=_as_option_array)
    solver: diffrax.AbstractSolver
    rtol: jax.Array = eqx.field(converter=_as_option_array)
    atol: jax.Array = eqx.field(converter=_as_option_array)
    max_steps: int = eqx.field(static=True)
    adjoint: diffrax.AbstractAdjoint

    def __check_init__(self):
        for name in ("smoothing", "relaxation", "rtol", "atol"):
            _check_field("", name, getattr(self, name), "", ">0")


def _solve(d, sc, t_end, opts: SmoothOptions, saveat):
    return diffeqsolve(
        diffrax.ODETerm(_field),
        opts.solver,
        0.0,
        t_end,
        None,
        jnp.zeros(3, d.a.dtype),
        args=(d, sc),
        stepsize_controller=_controller(opts.rtol, opts.atol, d),
        saveat=saveat,
        max_steps=opts.max_steps,
        adjoint=opts.adjoint,
        throw=False,
    )


@filter_jit
def _simulate(params, apparatus, ts, opts):
    valid, d, apparatus = _sanitise(params, apparatus)
    sc = _scales(d, opts.smoothing, opts.relaxation)
    t_unit = time_scale(apparatus)
    tt = ts / t_unit
    order = jnp.argsort(tt)
    tt_sorted = tt[order]
    sol = _solve(d, sc, tt_sorted[-1], opts, diffrax.SaveAt(ts=tt_sorted))
    ys = jnp.zeros_like(sol.ys).at[order].set(sol.ys)
    _, friction = jax.vmap(lambda t, y: _field_parts(t, y, d, sc))(tt, ys)
    # tt < 0: a negative traced time (concrete ones are refused by simulate_smooth).
    bad = ~valid | (sol.result != diffrax.RESULTS.successful) | (tt < 0)
    s, v = ys[:, 0], ys[:, 1]
    x_unit = length_scale(apparatus)
    return Trajectory(
        t=ts,
        x=jnp.where(bad, jnp.nan, (d.a * tt - s) * x_unit),
        v=jnp.where(bad, jnp.nan, v * velocity_scale(apparatus)),
        dx=jnp.where(bad, jnp.nan, s * x_unit),
        F=jnp.where(bad, jnp.nan, friction * force_scale(apparatus)),
    )


def simulate_smooth(
    params: FrictionParams,
    apparatus: Apparatus,
    ts,
    *,
    smoothing: float = DEFAULT_SMOOTHING,
    relaxation: float = DEFAULT_RELAXATION,
    solver: diffrax.AbstractSolver = diffrax.Tsit5(),
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 65536,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> Trajectory:
    """Trajectory of the smoothed ODE at times ``ts`` (s), from a relaxed spring at rest.

    One continuous ODE with the stick/slip switch and the fluidization-clock reset smoothed
    over the scale ``smoothing`` (module docstring of ``granfric._smooth`` and
    ``docs/smoothing.md``), so ``jax.grad`` and ``jax.vmap`` pass straight through.

    Args:
        params, apparatus: the model.
        ts: 1-D array of times, s (any order).
        smoothing: dimensionless smoothing scale ε (force width ε F_max, velocity width ε V).
        relaxation: stuck-state relaxation time as a fraction of F_max/(k V).
        solver: any diffrax solver (explicit Tsit5 by default: the formulation is not stiff).
        rtol, atol: tolerances in the paper's dimensionless variables.
        max_steps: solver step limit; the result is NaN if it is exceeded.
        adjoint: diffrax adjoint.

    Returns:
        A :class:`Trajectory`; ``F`` is the total friction force on the plate, N.
    """
    opts = SmoothOptions(smoothing, relaxation, solver, rtol, atol, max_steps, adjoint)
    ts = jnp.atleast_1d(jnp.asarray(ts, dtype=float))
    if not isinstance(ts, jax.core.Tracer) and bool(jnp.any(ts < 0)):
        raise ValueError(f"ts must be times >= 0 s (from the start, relaxed at rest); got {ts}")
    ts, n = _bucketed(ts)  # one compiled program per bucket of grid lengths
    with status_reported_checks():  # a failed solve is reported as NaN
        return _unpadded(_simulate(params, apparatus, ts, opts), n)


# --- cycle observables of a smoothed run ------------------------------------------------


def _refine_root(g, lo, hi, iterations=60):
    """Root of g in [lo, hi] (g(lo) and g(hi) of opposite signs): bisection, then one Newton
    step whose derivative is that of the implicit function theorem."""
    lo, hi = jax.lax.stop_gradient((lo, hi))
    g_lo = jnp.sign(g(lo))

    def body(_, bracket):
        a, b = bracket
        m = 0.5 * (a + b)
        same = jnp.sign(g(m)) == g_lo
        return jnp.where(same, m, a), jnp.where(same, b, m)

    a, b = jax.lax.fori_loop(0, iterations, body, jax.lax.stop_gradient((lo, hi)))
    t = jax.lax.stop_gradient(0.5 * (a + b))
    value, slope = jax.jvp(g, (t,), (jnp.ones_like(t),))
    return t - value / jax.lax.stop_gradient(slope)


def _crossings(values, valid, upward):
    """Mask of step intervals [i, i+1] over which ``values`` crosses zero."""
    a, b = values[:-1], values[1:]
    ok = valid[:-1] & valid[1:]
    return ok & ((a <= 0) & (b > 0) if upward else (a > 0) & (b <= 0))


def _last_index(mask, before=None):
    idx = jnp.arange(mask.shape[0])
    if before is not None:
        mask = mask & (idx < before)
    return jnp.max(jnp.where(mask, idx, -1))


def _first_index(mask, after):
    idx = jnp.arange(mask.shape[0])
    big = mask.shape[0] + 1
    found = jnp.min(jnp.where(mask & (idx > after), idx, big))
    return jnp.where(found == big, -1, found)


@filter_jit
def _smooth_cycle(params, apparatus, t_end, n_cycles, opts):
    valid, d, apparatus = _sanitise(params, apparatus)
    sc = _scales(d, opts.smoothing, opts.relaxation)
    t_unit = time_scale(apparatus)
    given = jnp.isfinite(t_end)
    end = jnp.where(given, jnp.where(given, t_end, 1.0) / t_unit, _default_t_end(d, n_cycles))
    sol = _solve(d, sc, end, opts, diffrax.SaveAt(steps=True, dense=True))
    ts, ys = sol.ts, sol.ys
    have = jnp.isfinite(ts)
    v = ys[:, 1]

    def state(t):
        return sol.evaluate(t)

    up = _crossings(v - d.a, have, upward=True)
    down = _crossings(v - d.a, have, upward=False)
    stick = _crossings(v - sc.eta, have, upward=False)
    # Slip onset: the fluidization clock (reset to ~0 while stuck, running at unit rate
    # while sliding) passes a small value tau_mark; onset = that time − tau_mark.
    tau_mark = 0.05
    onset = _crossings(ys[:, 2] - tau_mark, have, upward=True)

    i2 = _last_index(up)
    i1 = _last_index(up, before=i2)
    i_down = _first_index(down, after=i1)
    i_stick = _first_index(stick, after=i_down)
    i_onset = _last_index(onset, before=i1 + 1)
    found = (i1 >= 0) & (i_down >= 0) & (i_down < i2) & (i_onset >= 0)
    restuck = found & (i_stick >= 0) & (i_stick < i2)

    def at(i):
        i = jnp.clip(i, 0, ts.shape[0] - 2)
        return ts[i], ts[i + 1]

    def root(g, i):
        lo, hi = at(i)
        return _refine_root(g, lo, hi)

    def v_minus(level):
        return lambda t: state(t)[1] - level

    t_up1 = root(v_minus(d.a), i1)
    t_up2 = root(v_minus(d.a), i2)
    t_down = root(v_minus(d.a), i_down)
    t_stick = root(v_minus(sc.eta), i_stick)
    t_onset = root(lambda t: state(t)[2] - tau_mark, i_onset) - tau_mark

    # Peak velocity: where the acceleration (from the vector field) changes sign.
    def accel(t):
        return _field(t, state(t), (d, sc))[1]

    t_peak = _refine_root(accel, t_up1, t_down)
    y_up, y_down, y_peak = state(t_up1), state(t_down), state(t_peak)

    nan = jnp.nan
    period = t_up2 - t_up1
    slip_duration = t_stick - t_onset
    stick_duration = period - slip_duration
    regime = jnp.where(
        ~restuck,
        STEADY_SLIDING,
        jnp.where(
            stick_duration < OSCILLATORY_STICK_FRACTION * slip_duration, OSCILLATORY, STICK_SLIP
        ),
    )
    # Steady sliding: no re-stick during the final part of the run.
    late = have & (ts > 0.5 * end)
    never_stuck_late = ~jnp.any(late & (v < sc.eta))
    solved = sol.result == diffrax.RESULTS.successful
    determined = restuck | never_stuck_late
    status = jnp.where(~valid, INVALID_INPUT, jnp.where(solved & determined, OK, UNDETERMINED))
    regime = jnp.where(restuck, regime, STEADY_SLIDING)
    show = valid & solved & restuck
    x_unit, v_unit = length_scale(apparatus), velocity_scale(apparatus)

    def si(x, unit):
        return jnp.where(show, x * unit, nan)

    return Cycle(
        period=si(period, t_unit),
        amplitude=si(y_up[0] - y_down[0], x_unit),
        dx_max=si(y_up[0], x_unit),
        dx_min=si(y_down[0], x_unit),
        v_max=si(y_peak[1], v_unit),
        slip_duration=si(slip_duration, t_unit),
        stick_duration=si(stick_duration, t_unit),
        dx_steady=jnp.where(valid, (d.F0 + d.b * d.a) * x_unit, nan),
        regime_code=jnp.where(valid & (status == OK), regime, -1),
        status=status,
    )


def smooth_cycle(
    params: FrictionParams,
    apparatus: Apparatus,
    *,
    t_end: float | None = None,
    n_cycles: int = 5,
    smoothing: float = DEFAULT_SMOOTHING,
    relaxation: float = DEFAULT_RELAXATION,
    solver: diffrax.AbstractSolver = diffrax.Tsit5(),
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 16384,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> Cycle:
    """Cycle observables of a smoothed run, from its last full cycle.

    The run starts from a relaxed spring at rest and lasts ``t_end`` seconds (default: the
    first loading plus about ``n_cycles`` cycles). The last full cycle is the interval
    between the last two upward crossings of ẋ = V (the δx maxima); within it the δx
    minimum (ẋ = V downwards), the peak velocity (ẍ = 0), the slip onset (from the
    fluidization clock) and the re-stick (ẋ = η downwards) are located on the solver's
    dense output by
    bisection, then one Newton step that makes them differentiable (implicit function
    theorem). Steady sliding: no re-stick in the second half of the run.

    Args:
        params, apparatus: the model.
        t_end: run length, s.
        n_cycles: cycles to simulate when ``t_end`` is not given.
        smoothing, relaxation, solver, rtol, atol, max_steps, adjoint: as in
            :func:`simulate_smooth`.

    Returns:
        A :class:`Cycle` (SI), with ``status`` 3 (undetermined) if the run holds fewer than
        two full cycles yet does re-stick.
    """
    opts = SmoothOptions(smoothing, relaxation, solver, rtol, atol, max_steps, adjoint)
    t_end_value = jnp.asarray(jnp.inf if t_end is None else t_end, dtype=float)
    return _smooth_cycle(params, apparatus, t_end_value, n_cycles, opts)
