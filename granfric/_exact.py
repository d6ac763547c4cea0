"""Exact event-driven solver of the stick-slip cycle.

Every slip starts from the same state (k δx = F_max, ẋ = 0, τ = 0), so the motion is
exactly periodic from the first slip on: one slip integration gives the whole limit cycle.
Stick phases are solved in closed form (δx grows at rate V); the slip is integrated with
``diffrax.diffeqsolve`` in the paper's dimensionless variables, split into segments at
the events that define the observables, each located by a root finder on the solver's
dense interpolant:

- ẋ = V (upwards: δx maximum; downwards: δx minimum),
- ẍ = 0 (downwards: velocity maximum; upwards: velocity minimum),
- ẋ = 0 (re-stick).

Grazing: near the critical drive speed the velocity dips just below zero inside one
solver step and comes back, so a sign check of ẋ at step ends misses the re-stick. The
acceleration changes sign transversally at the velocity minimum, so the minimum is
always found; if ẋ ≤ 0 there, the segment is integrated again up to the minimum itself,
where ẋ ≤ 0 at the final step guarantees the sign change, and the re-stick root is
located exactly.

Steady sliding is recognised by a bound that holds at any instant of a slip. In the
paper's units, u = ẋ − a obeys u'' + b u' + u = f(τ) with f = −F1 dE/dτ ≥ 0 the rate at
which fluidization removes friction (E = exp(−(α τ)^n)). Then H = u² + u'² satisfies
H' = 2 (f u' − b u'²) ≤ 2 f √H, so √H(τ) ≤ √H(τ1) + F1 E(τ1) for all τ ≥ τ1. The plate can
re-stick only where u = −a; so if √(u² + u'²) + F1 E < a at some instant τ1 of the slip, it
never sticks again. Checked at every event, this ends a steady-sliding slip as soon as it
is decided — usually at its first velocity minimum — instead of waiting for the
fluidization to saturate.
"""

from __future__ import annotations

import functools

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import optimistix as optx

from ._checks import status_reported_checks
from ._compile import filter_jit
from ._diffeqsolve import diffeqsolve
from ._dimensionless import (
    Dimensionless,
    force_scale,
    length_scale,
    time_scale,
    to_dimensionless,
    velocity_scale,
)
from ._friction import avrami_exponent_term
from ._params import (
    Apparatus,
    FrictionParams,
    _as_option_array,
    _check_field,
    in_graph_valid,
)
from ._results import (
    INVALID_INPUT,
    OK,
    OSCILLATORY,
    OSCILLATORY_STICK_FRACTION,
    SOLVER_FAILED,
    STEADY_SLIDING,
    STICK_SLIP,
    UNDETERMINED,
    Cycle,
    Trajectory,
)

#: (α τ)^n beyond which the fluidization is saturated to double precision.
SATURATION_EXPONENT = 36.0

# Outcomes of the slip integration.
_RUNNING, _RESTUCK, _STEADY, _UNDETERMINED, _FAILED = 0, 1, 2, 3, 4


# Stand-ins for invalid points of a traced batch (the paper's Fig 2 setup, which re-sticks).
# Made at first use, not at import: they are JAX arrays, and making one starts JAX's
# backend, after which XLA_FLAGS no longer take effect (granfric.configure_xla_cpu). The
# first use is usually inside a trace, where a new array would be that trace's tracer:
# ensure_compile_time_eval makes them concrete, as they were made at import before.
@functools.cache
def _safe_params() -> FrictionParams:
    with jax.ensure_compile_time_eval():
        return FrictionParams.paper()


@functools.cache
def _safe_apparatus() -> Apparatus:
    with jax.ensure_compile_time_eval():
        return Apparatus.paper_fig2()


def _acceleration(tau, s, v, d: Dimensionless):
    """Dimensionless plate acceleration while sliding: s − F0 − F1 exp(−(α̃τ)^n) − b̃ v."""
    return s - d.F0 - d.F1 * jnp.exp(-avrami_exponent_term(tau, d.alpha, d.n)) - d.b * v


def _slip_field(tau, y, args):
    d = args[0]
    s, v = y[0], y[1]
    return jnp.stack([d.a - v, _acceleration(tau, s, v, d)])


# Event functions, in the order diffrax gives precedence when several change sign in one
# step: (ẋ = V, ẍ = 0, ẋ = 0). All are "downcrossing" events (direction=False): a crossing
# is recognised only from a strictly positive value, so an event that starts a segment at
# its own zero cannot fire again at once. Sign factors orient each function for the
# crossing expected next; a disabled event returns a constant.
def _cond_drive_speed(t, y, args, **kwargs):
    d, sign_v, sign_a, enabled = args
    return jnp.where(enabled[0], sign_v * (y[1] - d.a), 1.0)


def _cond_velocity_extremum(t, y, args, **kwargs):
    d, sign_v, sign_a, enabled = args
    return jnp.where(enabled[1], sign_a * _acceleration(t, y[0], y[1], d), 1.0)


def _cond_restick(t, y, args, **kwargs):
    d, sign_v, sign_a, enabled = args
    return jnp.where(enabled[2], y[1], 1.0)


_EV_V, _EV_A, _EV_STICK, _NO_EVENT = 0, 1, 2, -1
#: Velocity minima within this many solver errors of zero re-stick (a tangential re-stick).
_MARGINAL = 10.0
#: An oriented event function below -_PASSED_TOL at a segment's end crossed earlier in it.
_PASSED_TOL = 1e-9


class _BracketState(eqx.Module):
    lower: jax.Array
    upper: jax.Array
    f_lower: jax.Array
    f_upper: jax.Array
    side: jax.Array
    step_size: jax.Array
    f_value: jax.Array


def _summed_value(fn, y, args):
    f, aux = fn(y, args)
    return sum(jax.tree.leaves(f)), aux


class _EventRegulaFalsi(optx.AbstractRootFinder):
    """Bracketed root finder for diffrax's event location (Illinois regula falsi).

    diffrax hands the root finder a tuple with one entry per event function — the entries of
    events that did not trigger are identically zero — and the bracket [t_prev, t_next] of the
    step over which the triggered one changed sign. Working on the sum, this method keeps the
    root bracketed (Newton's method does not: near a grazing re-stick the velocity has a
    double root and zero slope at the step end, where Newton would start) and converges
    superlinearly. A degenerate bracket (no sign change, e.g. a zero-length solve) returns
    its upper end, which is what diffrax expects when no event fired.
    """

    rtol: float
    atol: float
    norm = staticmethod(optx.max_norm)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        lower = jnp.asarray(options["lower"], y.dtype)
        upper = jnp.asarray(options["upper"], y.dtype)
        f_lower, _ = _summed_value(fn, lower, args)
        f_upper, _ = _summed_value(fn, upper, args)
        return _BracketState(
            lower=lower,
            upper=upper,
            f_lower=f_lower,
            f_upper=f_upper,
            side=jnp.asarray(0),
            step_size=jnp.asarray(jnp.inf, y.dtype),
            f_value=f_upper,
        )

    def step(self, fn, y, args, options, state, tags):
        f_y, aux = _summed_value(fn, y, args)
        in_lower_half = jnp.sign(f_y) == jnp.sign(state.f_lower)
        lower = jnp.where(in_lower_half, y, state.lower)
        f_lower = jnp.where(in_lower_half, f_y, state.f_lower)
        upper = jnp.where(in_lower_half, state.upper, y)
        f_upper = jnp.where(in_lower_half, state.f_upper, f_y)
        # Illinois: halve the stale end's value when the same end is kept twice.
        f_upper = jnp.where(in_lower_half & (state.side == 1), 0.5 * f_upper, f_upper)
        f_lower = jnp.where(~in_lower_half & (state.side == -1), 0.5 * f_lower, f_lower)
        side = jnp.where(in_lower_half, 1, -1)
        denom = f_upper - f_lower
        secant = (lower * f_upper - upper * f_lower) / jnp.where(denom == 0, 1.0, denom)
        inside = (
            (denom != 0)
            & (secant > jnp.minimum(lower, upper))
            & (secant < jnp.maximum(lower, upper))
        )
        new_y = jnp.where(inside, secant, 0.5 * (lower + upper))
        bracketed = jnp.sign(state.f_lower) != jnp.sign(state.f_upper)
        new_y = jnp.where(bracketed & (f_y != 0), new_y, y)
        new_state = _BracketState(
            lower=lower,
            upper=upper,
            f_lower=f_lower,
            f_upper=f_upper,
            side=side,
            step_size=jnp.abs(new_y - y),
            f_value=f_y,
        )
        return new_y, new_state, aux

    def terminate(self, fn, y, args, options, state, tags):
        scale = self.atol + self.rtol * jnp.abs(y)
        bracketed = jnp.sign(state.f_lower) != jnp.sign(state.f_upper)
        done = (
            ~bracketed
            | (state.f_value == 0)
            | (jnp.abs(state.upper - state.lower) < scale)
            | (state.step_size < scale)
        )
        return done, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


class SolverOptions(eqx.Module):
    """Numerical settings of the exact solver (dimensionless tolerances).

    The tolerances are arrays, not Python floats, which ``eqx.filter_jit`` would treat as
    static: every tolerance shares one compiled program."""

    solver: diffrax.AbstractSolver = diffrax.Dopri5()
    rtol: jax.Array = eqx.field(default=1e-10, converter=_as_option_array)
    atol: jax.Array = eqx.field(default=1e-12, converter=_as_option_array)
    max_steps: int = eqx.field(static=True, default=4096)
    max_segments: int = eqx.field(static=True, default=24)
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint()

    def __check_init__(self):
        for name in ("rtol", "atol"):
            _check_field("", name, getattr(self, name), "", ">0")


def _horizon(d: Dimensionless):
    """Slip-time horizon: saturation time plus several natural periods."""
    return (SATURATION_EXPONENT ** (1.0 / d.n)) / d.alpha + 16.0 * jnp.pi / jnp.maximum(
        jnp.sqrt(jnp.abs(1.0 - 0.25 * d.b**2)), 0.05
    )


def _slip(d: Dimensionless, opts: SolverOptions):
    """One slip from onset (:func:`_slip_solve`), with its reverse-mode derivative traced
    with the libraries' runtime checks off (``_checks.status_reported_checks``).

    The public functions trace the solve itself inside ``status_reported_checks``, but JAX
    builds a reverse-mode derivative later, when the caller's ``jax.grad`` transposes it:
    outside that block. The transpose of the event time's implicit derivative (optimistix,
    through lineax) then carried lineax's check as a host callback, which kept every
    ``jax.grad`` of the exact solver out of JAX's persistent cache and would raise for a
    whole batch at one bad point. With the default adjoint (``RecursiveCheckpointAdjoint``,
    which has no forward mode anyway) the slip is a custom VJP whose forward and backward
    passes both run inside the block; other adjoints (``ForwardMode`` for the fits) keep
    the plain function, so forward mode still passes through.
    """
    if type(opts.adjoint) is diffrax.RecursiveCheckpointAdjoint:
        return _slip_checks_off_in_reverse(d, opts)
    return _slip_solve(d, opts)


@eqx.filter_custom_vjp
def _slip_checks_off_in_reverse(d, opts):
    return _slip_solve(d, opts)


@_slip_checks_off_in_reverse.def_fwd
def _slip_fwd(perturbed, d, opts):
    del perturbed
    with status_reported_checks():
        out, vjp = eqx.filter_vjp(lambda d_: _slip_solve(d_, opts), d)
    return out, (out, vjp)


@_slip_checks_off_in_reverse.def_bwd
def _slip_bwd(residuals, g, perturbed, d, opts):
    del perturbed, d, opts
    out, vjp = residuals
    # filter_vjp wants a cotangent for every floating output; the custom VJP gives None
    # for those not differentiated, and for the integer ones (which take None).
    ct = jax.tree.map(
        lambda o, c: (jnp.zeros_like(o) if c is None else c) if eqx.is_inexact_array(o) else None,
        out,
        g,
        is_leaf=lambda x: x is None,
    )
    with status_reported_checks():
        return vjp(ct)[0]


def _slip_solve(d: Dimensionless, opts: SolverOptions):
    """Integrate one slip from onset; return the event-derived quantities (dimensionless).

    Each segment ends at the first event diffrax reports. diffrax gives precedence by order
    when several event functions change sign within one step, which need not be order in
    time; so at a segment's end every other event function is checked, and if one has
    already crossed (it is past zero at the end), the segment is integrated again up to that
    end with the reported event disabled. The earlier crossing then changes sign by the
    final step at the latest, so it cannot be missed. The grazing re-stick (ẋ dips below
    zero and back within one step) is the case where the velocity minimum is reported and
    ẋ <= 0 there.
    """
    term = diffrax.ODETerm(_slip_field)
    controller = diffrax.PIDController(rtol=opts.rtol, atol=opts.atol)
    root_finder = _EventRegulaFalsi(rtol=1e-11, atol=1e-11)
    event = diffrax.Event(
        (_cond_drive_speed, _cond_velocity_extremum, _cond_restick),
        root_finder=root_finder,
        direction=False,
    )
    horizon = _horizon(d)
    dtype = d.a.dtype
    inf = jnp.asarray(jnp.inf, dtype)

    init = dict(
        t0=jnp.zeros((), dtype),
        y0=jnp.stack([d.F_max, jnp.zeros((), dtype)]),
        t1=horizon,
        sign_v=-jnp.ones((), dtype),  # ẋ < V at onset: the next crossing of V is upwards
        sign_a=jnp.ones((), dtype),  # ẍ > 0 just after onset: the next extremum is a maximum
        disabled=jnp.asarray(_NO_EVENT),
        outcome=jnp.asarray(_RUNNING),
        dx_max=-inf,
        t_dx_max=jnp.asarray(jnp.nan, dtype),  # time of the force peak (largest δx)
        dx_min=inf,
        v_max=-inf,
        t_end=jnp.asarray(jnp.nan, dtype),
        s_end=jnp.asarray(jnp.nan, dtype),
    )

    def segment(carry, _):
        active = carry["outcome"] == _RUNNING
        enabled = jnp.arange(3) != carry["disabled"]

        def run(carry):
            t1 = jnp.where(active, carry["t1"], carry["t0"])
            sol = diffeqsolve(
                term,
                opts.solver,
                carry["t0"],
                t1,
                None,
                carry["y0"],
                args=(d, carry["sign_v"], carry["sign_a"], enabled),
                stepsize_controller=controller,
                event=event,
                max_steps=opts.max_steps,
                adjoint=opts.adjoint,
                throw=False,
            )
            ok = (sol.result == diffrax.RESULTS.successful) | (
                sol.result == diffrax.RESULTS.event_occurred
            )
            mask = jnp.stack(sol.event_mask)
            return sol.ts[-1], sol.ys[-1], mask, ok

        def skip(carry):
            return carry["t0"], carry["y0"], jnp.zeros(3, bool), jnp.asarray(True)

        t_e, y_e, mask, ok = jax.lax.cond(eqxi.unvmap_any(active), run, skip, carry)
        s_e, v_e = y_e[0], y_e[1]
        reported = jnp.where(jnp.any(mask), jnp.argmax(mask), _NO_EVENT)

        oriented = jnp.stack(
            [
                carry["sign_v"] * (v_e - d.a),
                carry["sign_a"] * _acceleration(t_e, s_e, v_e, d),
                v_e,
            ]
        )
        passed = jnp.stack([oriented[0] < -_PASSED_TOL, oriented[1] < -_PASSED_TOL, v_e <= 0])
        skipped = passed & enabled & (jnp.arange(3) != reported)
        live = active & ok
        redo = live & (reported != _NO_EVENT) & jnp.any(skipped)
        # A redo that finds nothing earlier: the disabled event happened at its end.
        which = jnp.where(
            (reported == _NO_EVENT) & (carry["disabled"] != _NO_EVENT), carry["disabled"], reported
        )
        process = live & ~redo
        hit_v = process & (which == _EV_V)
        hit_a = process & (which == _EV_A)
        hit_stick = process & (which == _EV_STICK)
        at_horizon = process & (which == _NO_EVENT)
        saturated = avrami_exponent_term(t_e, d.alpha, d.n) >= SATURATION_EXPONENT

        up_v = hit_v & (carry["sign_v"] < 0)
        down_v = hit_v & (carry["sign_v"] > 0)
        v_peak = hit_a & (carry["sign_a"] > 0)
        v_trough = hit_a & (carry["sign_a"] < 0)
        # Both tests below are equalities all along the slip when b = F1 = 0 (ẋ = V(1 − cos τ)
        # touches zero at τ = 2π): a slack of the solver's error keeps rounding from deciding.
        slack = _MARGINAL * (opts.rtol * d.a + opts.atol)
        restuck = hit_stick | (v_trough & (v_e <= slack))
        # The bound of the module docstring: √(u² + u'²) + F1 E < a ⇒ never sticks again.
        u, du = v_e - d.a, _acceleration(t_e, s_e, v_e, d)
        remaining = d.F1 * jnp.exp(-avrami_exponent_term(t_e, d.alpha, d.n))
        never_sticks = (v_e > slack) & (jnp.sqrt(u**2 + du**2) + remaining < d.a - slack)
        steady = (process & ~restuck & never_sticks) | (
            (v_trough | at_horizon) & (v_e > slack) & saturated
        )

        outcome = carry["outcome"]
        outcome = jnp.where(restuck, _RESTUCK, outcome)
        outcome = jnp.where(steady, _STEADY, outcome)
        outcome = jnp.where(at_horizon & ~steady, _UNDETERMINED, outcome)
        outcome = jnp.where(active & ~ok, _FAILED, outcome)

        new = dict(carry)
        new["outcome"] = outcome
        new["dx_max"] = jnp.where(up_v, jnp.maximum(carry["dx_max"], s_e), carry["dx_max"])
        new["t_dx_max"] = jnp.where(up_v & (s_e > carry["dx_max"]), t_e, carry["t_dx_max"])
        new["dx_min"] = jnp.where(down_v, jnp.minimum(carry["dx_min"], s_e), carry["dx_min"])
        new["v_max"] = jnp.where(v_peak, jnp.maximum(carry["v_max"], v_e), carry["v_max"])
        new["sign_v"] = jnp.where(hit_v, -carry["sign_v"], carry["sign_v"])
        new["sign_a"] = jnp.where(hit_a, -carry["sign_a"], carry["sign_a"])
        new["t_end"] = jnp.where(restuck, t_e, carry["t_end"])
        new["s_end"] = jnp.where(restuck, s_e, carry["s_end"])
        new["disabled"] = jnp.where(redo, reported, _NO_EVENT)
        new["t1"] = jnp.where(redo, t_e, horizon)
        new["t0"] = jnp.where(process, t_e, carry["t0"])
        new["y0"] = jnp.where(process, y_e, carry["y0"])
        return new, None

    final, _ = jax.lax.scan(segment, init, None, length=opts.max_segments)
    return final


def _dimensionless_cycle(d: Dimensionless, opts: SolverOptions):
    """Cycle observables in dimensionless units, plus regime and status codes."""
    r = _slip(d, opts)
    outcome = r["outcome"]
    restuck = outcome == _RESTUCK
    nan = jnp.asarray(jnp.nan, d.a.dtype)

    slip_duration = jnp.where(restuck, r["t_end"], nan)
    # A tangential re-stick ends the slip at k δx = F_max up to rounding: no stick.
    stick_duration = jnp.where(restuck, jnp.maximum(d.F_max - r["s_end"], 0.0) / d.a, nan)
    period = slip_duration + stick_duration
    dx_max = jnp.where(restuck, r["dx_max"], nan)
    dx_min = jnp.where(restuck, r["dx_min"], nan)
    v_max = jnp.where(restuck, r["v_max"], nan)
    regime = jnp.where(
        outcome == _STEADY,
        STEADY_SLIDING,
        jnp.where(
            stick_duration < OSCILLATORY_STICK_FRACTION * slip_duration, OSCILLATORY, STICK_SLIP
        ),
    )
    status = jnp.where(
        restuck | (outcome == _STEADY),
        OK,
        jnp.where(outcome == _FAILED, SOLVER_FAILED, UNDETERMINED),
    )
    return dict(
        period=period,
        amplitude=dx_max - dx_min,
        dx_max=dx_max,
        dx_min=dx_min,
        v_max=v_max,
        slip_duration=slip_duration,
        stick_duration=stick_duration,
        dx_steady=d.F0 + d.b * d.a,
        regime_code=regime,
        status=status,
        s_end=r["s_end"],
    )


def _clip_to_slip(tau, tau_end=None):
    """``tau`` clipped to the slip [0, ``tau_end``] (no end: [0, ∞)), with the derivative
    of ``tau`` itself inside it, both ends included. Not ``jnp.clip`` alone: at a time
    exactly on a bound its derivative is split between the two sides, halving the time
    derivative there, and the fits put samples exactly on onsets at their start (a series
    fit's t_offset is its first sample's time; an event fit's onset shift is 0, and the
    catalogue puts every onset on a sample)."""
    inside = tau >= 0.0 if tau_end is None else (tau >= 0.0) & (tau <= tau_end)
    return jnp.where(inside, tau, jnp.clip(tau, 0.0, tau_end))


def _sanitise(params: FrictionParams, apparatus: Apparatus):
    """Replace invalid (traced) inputs by safe ones so a batch never crashes or hangs.

    The SI inputs themselves are replaced, before anything is derived from them: a NaN scale
    (e.g. √(M/k) at k < 0) masked only afterwards would still meet a zero cotangent in the
    backward pass, and 0 · NaN = NaN would reach the event root finder's linear solve.
    """
    valid = in_graph_valid(params, apparatus)

    def pick(tree, safe):
        return jax.tree.map(lambda x, s: jnp.where(valid, x, s), tree, safe)

    apparatus = pick(apparatus, _safe_apparatus())
    return valid, to_dimensionless(pick(params, _safe_params()), apparatus), apparatus


def stick_slip_cycle(
    params: FrictionParams,
    apparatus: Apparatus,
    *,
    solver: diffrax.AbstractSolver = diffrax.Dopri5(),
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 4096,
    max_segments: int = 24,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> Cycle:
    """Observables of the stick-slip limit cycle, from the exact event-driven solver.

    The plate obeys M ẍ = k δx − F with δx = V t − x; while sliding F is the
    Furukawa–Hayakawa dynamic friction M g [F0 + F1 exp(−(α τ)^n)] + b ẋ (τ: time since
    the slip began); while stuck F = k δx, up to F_max = (F0 + F1) M g. The slip is
    integrated with ``diffrax`` and its events located by root finding, so period,
    amplitude and the other observables are exact to the solver tolerance, and
    differentiable in every field of ``params`` and ``apparatus`` (event times through the
    implicit function theorem).

    Args:
        params: friction law.
        apparatus: spring constant, plate mass, drive speed, gravity.
        solver: diffrax solver for the slip phase (explicit: the slip is not stiff; Dopri5
            measured fastest at equal accuracy, benchmarks/bench_core.py).
        rtol, atol: tolerances, in the paper's dimensionless variables (all of order one).
        max_steps: maximum solver steps per event segment.
        max_segments: maximum event segments per slip (4 for an ordinary stick-slip cycle).
        adjoint: diffrax adjoint; use ``diffrax.ForwardMode()`` for ``jax.jacfwd``.

    Returns:
        A :class:`Cycle` (SI units). Its ``status`` is nonzero, and the observables NaN,
        for invalid inputs inside a traced batch, for a solver failure, or if the slip
        neither re-sticks nor settles within ``max_segments`` segments.

    Example:
        >>> import granfric as gf
        >>> c = gf.stick_slip_cycle(gf.FrictionParams.paper(), gf.Apparatus.paper_fig2())
        >>> c.regime
        'stick-slip'

    References:
        A. Furukawa and H. Hayakawa, "A Simple Model for Sheared Granular Layers", Eqs. (2)–(6).
    """
    opts = SolverOptions(solver, rtol, atol, max_steps, max_segments, adjoint)
    with status_reported_checks():  # failures are reported in ``status``
        return _cycle_si(params, apparatus, opts)


@filter_jit
def _cycle_si(params, apparatus, opts):
    valid, d, apparatus = _sanitise(params, apparatus)
    c = _dimensionless_cycle(d, opts)
    t_unit, x_unit, v_unit = (
        time_scale(apparatus),
        length_scale(apparatus),
        velocity_scale(apparatus),
    )
    nan = jnp.nan

    def si(x, unit):
        return jnp.where(valid, x * unit, nan)

    return Cycle(
        period=si(c["period"], t_unit),
        amplitude=si(c["amplitude"], x_unit),
        dx_max=si(c["dx_max"], x_unit),
        dx_min=si(c["dx_min"], x_unit),
        v_max=si(c["v_max"], v_unit),
        slip_duration=si(c["slip_duration"], t_unit),
        stick_duration=si(c["stick_duration"], t_unit),
        dx_steady=si(c["dx_steady"], x_unit),
        regime_code=jnp.where(valid, c["regime_code"], -1),
        status=jnp.where(valid, c["status"], INVALID_INPUT),
    )


@filter_jit
def _trajectory(params, apparatus, ts, opts, traj_max_steps):
    valid, d, apparatus = _sanitise(params, apparatus)
    c = _dimensionless_cycle(d, opts)
    t_unit, x_unit, v_unit = (
        time_scale(apparatus),
        length_scale(apparatus),
        velocity_scale(apparatus),
    )
    tt = jnp.asarray(ts) / t_unit
    t_onset = d.F_max / d.a  # first slip: the spring starts relaxed
    restuck = jnp.isfinite(c["period"])
    period = jnp.where(restuck, c["period"], jnp.inf)
    slip_duration = jnp.where(restuck, c["slip_duration"], jnp.inf)
    since = tt - t_onset
    cycles = jnp.where(restuck, jnp.floor(jnp.maximum(since, 0.0) / period), 0.0)
    phase = jnp.where(restuck, since - cycles * period, since)
    sliding = (since > 0) & (phase < slip_duration)

    # One solve of the slip from onset, saved at the phases that fall inside a slip (a phase
    # rounded below 0 at 0).
    tau = _clip_to_slip(jnp.where(sliding, phase, 0.0))
    order = jnp.argsort(tau)
    tau_sorted = tau[order]
    tau_end = jnp.maximum(tau_sorted[-1], 0.0)
    sol = diffeqsolve(
        diffrax.ODETerm(_slip_field),
        opts.solver,
        0.0,
        tau_end,
        None,
        jnp.stack([d.F_max, 0.0]),
        args=(d,),
        stepsize_controller=diffrax.PIDController(rtol=opts.rtol, atol=opts.atol),
        saveat=diffrax.SaveAt(ts=tau_sorted),
        max_steps=traj_max_steps,
        adjoint=opts.adjoint,
        throw=False,
    )
    ys = jnp.zeros_like(sol.ys).at[order].set(sol.ys)
    s_slip, v_slip = ys[:, 0], ys[:, 1]
    s_stick = jnp.where(since <= 0, d.a * tt, c["s_end"] + d.a * (phase - slip_duration))
    s = jnp.where(sliding, s_slip, s_stick)
    v = jnp.where(sliding, v_slip, 0.0)
    friction_slip = d.F0 + d.F1 * jnp.exp(-avrami_exponent_term(tau, d.alpha, d.n)) + d.b * v_slip
    friction = jnp.where(sliding, friction_slip, s)
    x = d.a * tt - s
    bad = ~valid | (sol.result != diffrax.RESULTS.successful)
    nan = jnp.nan
    return Trajectory(
        t=jnp.asarray(ts),
        x=jnp.where(bad, nan, x * x_unit),
        v=jnp.where(bad, nan, v * v_unit),
        dx=jnp.where(bad, nan, s * x_unit),
        F=jnp.where(bad, nan, friction * force_scale(apparatus)),
    )


def _bucketed(ts):
    """Concrete save times padded (repeating the last) to a bucket length, and their count.

    A compiled trajectory is specialised to the number of save times, so without buckets
    every new time grid in a session (a notebook, a test, a plot) compiled the solver again;
    with them, all grids of up to 16 times share one program, up to 32 the next, and so on
    (beyond 65536 times, multiples of 16384, so padding never costs more than a quarter).
    Traced times (inside a user's jit or vmap) keep their length: the shape is fixed there.
    """
    n = ts.shape[-1]
    if isinstance(ts, jax.core.Tracer) or ts.ndim != 1 or n == 0:
        return ts, n
    size = max(16, 1 << (n - 1).bit_length()) if n <= 65536 else -(-n // 16384) * 16384
    if size == n:
        return ts, n
    return jnp.concatenate([ts, jnp.full(size - n, ts[-1], ts.dtype)]), n


def _unpadded(trajectory, n):
    """The trajectory at the first ``n`` save times (a no-op when nothing was padded)."""
    if trajectory.t.shape[-1] == n:
        return trajectory
    return jax.tree.map(lambda x: x[..., :n], trajectory)


def simulate_exact(
    params: FrictionParams,
    apparatus: Apparatus,
    ts,
    *,
    solver: diffrax.AbstractSolver = diffrax.Dopri5(),
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 16384,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> Trajectory:
    """Exact trajectory at times ``ts`` (s), starting from a relaxed spring at rest at t = 0.

    The first stick lasts F_max/(k V); from the first slip on the motion is the limit cycle
    of :func:`stick_slip_cycle` (or, in steady sliding, one slip that never ends). The
    trajectory is NaN where the solver failed or the inputs are invalid.

    Args:
        params, apparatus: the model.
        ts: 1-D array of times, s (any order).
        solver, rtol, atol, adjoint: as in :func:`stick_slip_cycle`.
        max_steps: maximum solver steps for the slip integration (steady sliding over long
            times needs many).

    Returns:
        A :class:`Trajectory` with t, x, v, dx = V t − x, and the friction force F (N).
    """
    opts = SolverOptions(solver, rtol, atol, 4096, 24, adjoint)
    ts, n = _bucketed(jnp.atleast_1d(jnp.asarray(ts, dtype=float)))
    with status_reported_checks():  # a failed solve is reported as NaN
        return _unpadded(_trajectory(params, apparatus, ts, opts, max_steps), n)
