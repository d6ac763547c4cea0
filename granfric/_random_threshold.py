"""Stick-slip with a random slip threshold: one independent slip per event.

The deterministic model slips every time k δx reaches the same F_max = (F0 + F1) M g, so
its motion is periodic. Real stick-slip is irregular (event sizes scatter by tens of per
cent); the simplest extension that keeps the Furukawa–Hayakawa slip is a threshold drawn
afresh for each event: slip i starts when k δx reaches (F0 + F1_i) M g, with F1_i drawn
from Normal(F1, F1_sd) truncated to F1_i > 0, and slides under

    F_d = M g [F0 + F1_i (1 − θ(τ))] + b ẋ,     θ(τ) = 1 − exp(−(α τ)^n),

until it re-sticks; the stick then loads at k V until the next threshold. Every slip starts
from rest at its own threshold, so given the F1_i the slips are independent: one vmapped
call of the exact solver's slip integration (``granfric._exact._slip``, the one behind
:func:`~granfric.stick_slip_cycle`) per event, and the sticks in closed form. With
F1_sd = 0 every event is the deterministic cycle's slip, bit for bit.

If a threshold lies below the force at the previous re-stick (possible only when the
fluidization has not saturated by the re-stick and the next F1_i is smaller than what is
left of the previous one), the next slip starts at once: its stick lasts 0. The slip is
still solved from rest at its own threshold (the force then steps down by the difference,
a case the flag ``restick_above_threshold`` marks).
"""

from __future__ import annotations

import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checks import status_reported_checks
from ._compile import filter_jit
from ._diffeqsolve import diffeqsolve
from ._dimensionless import (
    Dimensionless,
    time_scale,
    to_dimensionless,
    velocity_scale,
)
from ._exact import (
    _FAILED,
    _RESTUCK,
    _STEADY,
    SolverOptions,
    _clip_to_slip,
    _safe_apparatus,
    _safe_params,
    _sanitise,
    _slip,
    _slip_field,
)
from ._params import Apparatus, FrictionParams
from ._results import INVALID_INPUT, OK, SOLVER_FAILED, STATUSES, UNDETERMINED

#: Status names of a slip event, indexed by ``SlipEvents.status``: the cycle's statuses and
#: "steady-sliding" for a slip that never re-sticks (every later event then never happens).
EVENT_STATUSES = STATUSES + ("steady-sliding",)
STEADY_SLIDING_EVENT = len(STATUSES)


class SlipEvents(eqx.Module):
    """Per-event observables of a random-threshold stick-slip run (SI; forces in M g).

    Every field is an array of shape (n_events,), in order of occurrence; the time origin
    is a relaxed spring at rest (the first stick lasts F_onset/(k V/(M g))).

    Attributes:
        t_onset: slip onset (k δx reaches the threshold), s.
        t_peak: time of the force maximum (the plate first reaches V), s.
        t_restick: re-stick, s.
        F_onset: threshold F0 + F1_i, in M g.
        F_peak: largest spring force of the slip, in M g.
        F_min: smallest spring force of the slip, in M g.
        F_restick: spring force at re-stick, in M g.
        drop: F_peak − F_restick, in M g.
        slip_duration: onset to re-stick, s.
        stick_duration: previous re-stick to this onset, s (NaN for the first event).
        recurrence: this onset to the next one, s (NaN for the last event).
        v_peak: peak plate velocity of the slip, m/s.
        F1_i: the event's drawn F1, in M g.
        status: index into ``EVENT_STATUSES`` (0 ok). An event that did not re-stick has NaN
            slip observables; the times of every later event are NaN.
        restick_above_threshold: the previous re-stick force exceeded this threshold.
    """

    t_onset: jax.Array
    t_peak: jax.Array
    t_restick: jax.Array
    F_onset: jax.Array
    F_peak: jax.Array
    F_min: jax.Array
    F_restick: jax.Array
    drop: jax.Array
    slip_duration: jax.Array
    stick_duration: jax.Array
    recurrence: jax.Array
    v_peak: jax.Array
    F1_i: jax.Array
    status: jax.Array
    restick_above_threshold: jax.Array

    @property
    def n(self) -> int:
        return int(np.shape(self.t_onset)[-1])

    @property
    def status_name(self):
        """Status name(s) per event, see ``EVENT_STATUSES`` (needs concrete values)."""
        codes = np.clip(np.asarray(self.status), 0, len(EVENT_STATUSES) - 1)
        return np.asarray(EVENT_STATUSES, dtype=object)[codes]

    def summary(self) -> dict:
        """Plain-Python summary over the events that re-stuck: count, mean and sd (ddof 1)
        of drop and recurrence, mean slip duration and peak velocity (SI, forces in M g).
        Statistics of fewer than one (two for an sd) finite values are None."""
        ok = np.asarray(self.status) == OK

        def stat(name, fn, least):
            x = np.asarray(getattr(self, name), float)[ok]
            x = x[np.isfinite(x)]
            return float(fn(x)) if x.size >= least else None

        return {
            "n": int(np.sum(ok)),
            "drop_mean": stat("drop", np.mean, 1),
            "drop_sd": stat("drop", lambda x: np.std(x, ddof=1), 2),
            "recurrence_mean": stat("recurrence", np.mean, 1),
            "recurrence_sd": stat("recurrence", lambda x: np.std(x, ddof=1), 2),
            "slip_duration_mean": stat("slip_duration", np.mean, 1),
            "v_peak_mean": stat("v_peak", np.mean, 1),
        }


#: Dimensionless stand-ins for an invalid event (the paper's Fig 2 case), as in _exact.
@functools.cache
def _safe_dimensionless() -> Dimensionless:
    """The stand-in for an invalid event (made at first use: ``_exact._safe_params``)."""
    with jax.ensure_compile_time_eval():
        return to_dimensionless(_safe_params(), _safe_apparatus())


def _event_dimensionless(d: Dimensionless, F1_i) -> Dimensionless:
    return Dimensionless(a=d.a, b=d.b, alpha=d.alpha, F0=d.F0, F1=F1_i, n=d.n)


@filter_jit
def _events(params, apparatus, F1_i, opts):
    valid_model, d, apparatus = _sanitise(params, apparatus)
    F1_i = jnp.asarray(F1_i, d.a.dtype)
    valid = valid_model & jnp.isfinite(F1_i) & (F1_i > 0)
    F1_safe = jnp.where(valid, F1_i, _safe_dimensionless().F1)

    r = jax.vmap(lambda f1: _slip(_event_dimensionless(d, f1), opts))(F1_safe)
    outcome = r["outcome"]
    restuck = valid & (outcome == _RESTUCK)
    nan = jnp.asarray(jnp.nan, d.a.dtype)
    status = jnp.where(
        restuck,
        OK,
        jnp.where(
            outcome == _STEADY,
            STEADY_SLIDING_EVENT,
            jnp.where(outcome == _FAILED, SOLVER_FAILED, UNDETERMINED),
        ),
    )
    status = jnp.where(valid, status, INVALID_INPUT)

    threshold = d.F0 + F1_safe
    slip = jnp.where(restuck, r["t_end"], nan)
    s_end = jnp.where(restuck, r["s_end"], nan)
    # Stick before event i (i >= 1): from the previous re-stick force up to this threshold.
    gap = threshold[1:] - s_end[:-1]
    stick = jnp.concatenate([jnp.full((1,), nan), jnp.maximum(gap, 0.0) / d.a])
    first_onset = threshold[0] / d.a
    # Onset i = first onset + Σ_{j<i} (slip_j + stick_{j+1}); NaN propagates past a slip
    # that never re-stuck, so later events get no times.
    steps = slip[:-1] + stick[1:]
    onset = first_onset + jnp.concatenate([jnp.zeros(1), jnp.cumsum(steps)])
    recurrence = jnp.concatenate([onset[1:] - onset[:-1], jnp.full((1,), nan)])

    t_unit, v_unit = time_scale(apparatus), velocity_scale(apparatus)

    def keep(x):
        return jnp.where(restuck, x, nan)

    F_peak = keep(r["dx_max"])
    return SlipEvents(
        t_onset=onset * t_unit,
        t_peak=(onset + keep(r["t_dx_max"])) * t_unit,
        t_restick=(onset + slip) * t_unit,
        F_onset=jnp.where(valid, threshold, nan),
        F_peak=F_peak,
        F_min=keep(r["dx_min"]),
        F_restick=s_end,
        drop=F_peak - s_end,
        slip_duration=slip * t_unit,
        stick_duration=stick * t_unit,
        recurrence=recurrence * t_unit,
        v_peak=keep(r["v_max"]) * v_unit,
        F1_i=F1_i,
        status=status,
        restick_above_threshold=jnp.concatenate([jnp.zeros(1, bool), gap < 0]),
    )


def _options(solver, rtol, atol, max_steps, max_segments, adjoint):
    return SolverOptions(solver, rtol, atol, max_steps, max_segments, adjoint)


def slips_from_thresholds(
    params: FrictionParams,
    apparatus: Apparatus,
    F1_i,
    *,
    solver: diffrax.AbstractSolver = diffrax.Dopri5(),
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 4096,
    max_segments: int = 24,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> SlipEvents:
    """Slip events for given per-event thresholds (F0 + F1_i) M g.

    Event i starts from rest when k δx = (F0 + F1_i) M g and slides under
    F_d = M g [F0 + F1_i (1 − θ(τ))] + b ẋ until ẋ = 0; the slip is the exact solver's
    (:func:`~granfric.stick_slip_cycle`), vmapped over the events; sticks load at k V.
    ``params.F1`` is not used (the F1_i replace it). Differentiable in ``params``,
    ``apparatus`` and ``F1_i`` (event times by the implicit function theorem).

    Args:
        params: friction law (α, b, F0, n; F1 ignored).
        apparatus: spring constant, plate mass, drive speed, gravity.
        F1_i: 1-D array, each event's F1, in M g (> 0; an invalid entry gets status
            "invalid-input" and NaN observables).
        solver, rtol, atol, max_steps, max_segments, adjoint: as in
            :func:`~granfric.stick_slip_cycle`.

    Returns:
        :class:`SlipEvents`, one entry per threshold.

    References:
        A. Furukawa and H. Hayakawa, "A Simple Model for Sheared Granular Layers", Eqs. (2)–(6),
        with F1 drawn per event.
    """
    F1_i = jnp.atleast_1d(jnp.asarray(F1_i, dtype=float))
    if F1_i.ndim != 1:
        raise ValueError(f"F1_i must be a 1-D array of thresholds, got shape {F1_i.shape}")
    opts = _options(solver, rtol, atol, max_steps, max_segments, adjoint)
    with status_reported_checks():  # failures are reported in ``status``
        return _events(params, apparatus, F1_i, opts)


def draw_thresholds(key, F1, F1_sd, n_events: int) -> jax.Array:
    """F1_i ~ Normal(F1, F1_sd) truncated to F1_i > 0, ``n_events`` draws (F1_sd = 0: F1).

    Args:
        key: a ``jax.random`` key.
        F1: mean of the untruncated normal, in M g (> 0).
        F1_sd: its standard deviation, in M g (>= 0).
        n_events: number of draws (>= 1).
    """
    _check_scalar("F1", F1, positive=True)
    _check_scalar("F1_sd", F1_sd, positive=False)
    if not isinstance(n_events, (int, np.integer)) or n_events < 1:
        raise ValueError(f"n_events = {n_events!r} is invalid: expected an integer >= 1")
    F1 = jnp.asarray(F1, float)
    F1_sd = jnp.asarray(F1_sd, float)
    sd_safe = jnp.where(F1_sd > 0, F1_sd, 1.0)
    z = jax.random.truncated_normal(key, -F1 / sd_safe, jnp.inf, (int(n_events),), float)
    return jnp.where(F1_sd > 0, F1 + F1_sd * z, jnp.full((int(n_events),), F1))


def _check_scalar(name, value, *, positive):
    if isinstance(value, jax.core.Tracer):
        return
    x = np.asarray(value, dtype=float)
    ok = np.isfinite(x) & ((x > 0) if positive else (x >= 0))
    if x.ndim or not ok:
        expected = "a finite scalar > 0" if positive else "a finite scalar >= 0"
        raise ValueError(f"{name} = {value!r} Mg is invalid: expected {expected} (Mg)")


def random_threshold_slips(
    params: FrictionParams,
    apparatus: Apparatus,
    key,
    *,
    F1_sd,
    n_events: int,
    **solver_kwargs,
) -> SlipEvents:
    """Stick-slip with a threshold drawn per event: F1_i ~ Normal(params.F1, F1_sd), > 0.

    Slip i starts when k δx reaches (F0 + F1_i) M g and slides under
    F_d = M g [F0 + F1_i (1 − θ(τ))] + b ẋ until it re-sticks (see
    :func:`slips_from_thresholds`). With ``F1_sd = 0`` every event is the slip of
    :func:`~granfric.stick_slip_cycle`: recurrence = period, F_peak − F_min = amplitude
    k/(M g), slip duration, peak velocity identical.

    Args:
        params: friction law; ``params.F1`` is the mean threshold excess, in M g.
        apparatus: spring, plate, drive.
        key: ``jax.random`` key of the draws.
        F1_sd: standard deviation of F1_i before truncation, in M g (>= 0).
        n_events: number of events.
        **solver_kwargs: passed to :func:`slips_from_thresholds`.

    Returns:
        :class:`SlipEvents`.

    Example:
        >>> import jax, granfric as gf
        >>> ev = gf.random_threshold_slips(gf.FrictionParams.paper(), gf.Apparatus.paper_fig2(),
        ...                                jax.random.key(0), F1_sd=0.03, n_events=5)
        >>> ev.status.tolist()
        [0, 0, 0, 0, 0]
    """
    F1_i = draw_thresholds(key, params.F1, F1_sd, n_events)
    return slips_from_thresholds(params, apparatus, F1_i, **solver_kwargs)


# ---------------------------------------------------------------------- sampled force
#: From this many times τ on, a slip's force is read from the solve's dense output instead
#: of being saved at each τ as the solver passes it (``diffrax.SaveAt(ts=τ)``). Saved at
#: each τ, a vmapped batch of slips writes its output one time after another in a loop
#: within the solver's loop, whose cost grows faster than the number of times; the dense
#: output's buffer of ``max_steps`` steps costs more for a few times. One call of the event
#: posterior's likelihood (4 slips × 2 chains, forward-mode tangents;
#: ``benchmarks/bench_event_map.py``, item 0, the two programs' calls alternating; two
#: runs): the 4 slips of k168_V1100 padded to K = 256 took 0.69-0.78 of the dense output's
#: time when saved, 0.90-0.92 at K = 512, 0.85-0.99 at K = 768 and 1.36-1.70 at K = 1024;
#: the 4 slips of k2254_V42 (K = 2240) 1.50-1.95 (68.1-96.8 ms against 35.0-64.5). The
#: crossover lies between 768 and 1024 samples; no bundled recording has windows there.
#: Both read the same interpolant of the same steps: the values are the same (bit for bit
#: in these cases).
DENSE_FROM = 700


def _slip_force(d: Dimensionless, tau_end, tau, opts: SolverOptions, velocity=False, dense=None):
    """Dimensionless spring force s (and, with ``velocity``, the slip velocity) at sorted τ
    in [0, τ_end] along a slip from rest; ``dense``: read from the dense output (default:
    from ``DENSE_FROM`` times on)."""
    if dense is None:
        dense = tau.shape[0] >= DENSE_FROM
    sol = diffeqsolve(
        diffrax.ODETerm(_slip_field),
        opts.solver,
        0.0,
        tau_end,
        None,
        jnp.stack([d.F_max, jnp.zeros((), d.a.dtype)]),
        args=(d,),
        stepsize_controller=diffrax.PIDController(rtol=opts.rtol, atol=opts.atol),
        saveat=diffrax.SaveAt(dense=True) if dense else diffrax.SaveAt(ts=tau),
        max_steps=opts.max_steps,
        adjoint=opts.adjoint,
        throw=False,
    )
    ok = sol.result == diffrax.RESULTS.successful
    ys = jax.vmap(sol.evaluate)(tau) if dense else sol.ys
    if velocity:
        return ys[:, 0], ys[:, 1], ok
    return ys[:, 0], ok


def _threshold_slip_force(params, apparatus, F_onset, tau, opts, slide_on=False, dense=None):
    """Force in M g at times τ (s, sorted) since the onset of a slip from rest at F_onset.

    A slip that does not re-stick gives NaN and status "undetermined". With ``slide_on``
    its force is instead the sliding solution over the whole of τ (the plate keeps
    sliding: no re-stick, no stick ramp after it), still with status "undetermined", and a
    fourth output says how far the slip is from re-sticking: the smallest slip velocity
    at the times τ after the fastest one, in units of V (0 for a slip that has re-stuck
    by the last τ: the plate is then at rest). Force and that velocity are continuous across
    the boundary where the slip stops re-sticking (there ẋ touches zero, and both branches
    leave that point with the same force), so a likelihood built on them has no cliff
    there; the slip duration is NaN for a slip that does not re-stick.
    """
    valid, d, apparatus = _sanitise(params, apparatus)
    F1_i = F_onset - d.F0
    valid = valid & jnp.isfinite(F1_i) & (F1_i > 0)
    safe_d = _safe_dimensionless()
    d = _event_dimensionless(d, jnp.where(valid, F1_i, safe_d.F1))
    d = jax.tree.map(lambda x, safe: jnp.where(valid, x, safe), d, safe_d)
    r = _slip(d, opts)
    restuck = r["outcome"] == _RESTUCK
    t_unit = time_scale(apparatus)
    tt = tau / t_unit
    if slide_on:
        # Still sliding: integrate to just past the last requested time. That end carries
        # no derivative and lies strictly beyond every save time: a save time equal to the
        # end of the solve, with a tangent, gives NaN under forward-mode Jacobians.
        last = jax.lax.stop_gradient(jnp.maximum(tt[-1], 1e-3))
        tau_end = jnp.where(restuck, r["t_end"], last * (1.0 + 1e-9) + 1e-9)
    else:
        tau_end = jnp.where(restuck, r["t_end"], 1.0)
    in_slip = _clip_to_slip(tt, tau_end)
    if slide_on:
        s_slip, v_slip, ok = _slip_force(d, tau_end, in_slip, opts, velocity=True, dense=dense)
    else:
        s_slip, ok = _slip_force(d, tau_end, in_slip, opts, dense=dense)
    after = r["s_end"] + d.a * (tt - tau_end)
    s = jnp.where(tt < 0, d.F_max + d.a * tt, jnp.where(tt > tau_end, after, s_slip))
    good = valid & restuck & ok
    status = jnp.where(good, OK, jnp.where(valid, UNDETERMINED, INVALID_INPUT))
    if slide_on:
        defined = valid & ok
        v = jnp.where((tt < 0) | (tt > tau_end), 0.0, v_slip) / d.a  # at rest when stuck
        after_peak = jnp.arange(tt.size) >= jnp.argmax(v)
        v_min = jnp.min(jnp.where(after_peak, v, jnp.inf))
        return (
            jnp.where(defined, s, jnp.nan),
            jnp.where(restuck, tau_end * t_unit, jnp.nan),
            status,
            jnp.where(defined, v_min, jnp.nan),
        )
    return jnp.where(good, s, jnp.nan), tau_end * t_unit, status


@filter_jit
def _threshold_slip_force_jit(params, apparatus, F_onset, tau, opts):
    return _threshold_slip_force(params, apparatus, F_onset, tau, opts)


def threshold_slip_force(
    params: FrictionParams,
    apparatus: Apparatus,
    F_onset,
    tau,
    *,
    solver: diffrax.AbstractSolver = diffrax.Dopri5(),
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_steps: int = 4096,
    max_segments: int = 24,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
):
    """Spring force k δx/(M g) around one slip that starts from rest at threshold F_onset.

    Before the onset (τ < 0) the stick ramp F_onset + (k V/(M g)) τ; during the slip the
    exact solution with F1_i = F_onset − F0; after the re-stick the next stick ramp. This
    is the model a recorded slip is compared with in an event-conditioned fit; it is
    jax-traceable and differentiable (vmap it over events).

    Args:
        params: friction law (``params.F1`` ignored).
        apparatus: spring, plate, drive.
        F_onset: threshold force, in M g (> F0).
        tau: 1-D array of times since onset, s, non-decreasing.
        solver, rtol, atol, max_steps, max_segments, adjoint: as in
            :func:`~granfric.stick_slip_cycle`.

    Returns:
        (F, slip_duration, status): F/(M g) at ``tau`` (NaN where status != 0), the slip
        duration (s) and a status code (``STATUSES``; "undetermined" for a slip that does not
        re-stick).
    """
    opts = _options(solver, rtol, atol, max_steps, max_segments, adjoint)
    tau = jnp.atleast_1d(jnp.asarray(tau, dtype=float))
    with status_reported_checks():  # a failed solve is reported as NaN
        return _threshold_slip_force_jit(params, apparatus, jnp.asarray(F_onset, float), tau, opts)


def sample_recording(
    params: FrictionParams,
    apparatus: Apparatus,
    events: SlipEvents,
    fs: float,
    *,
    t_end: float | None = None,
    noise: float = 0.0,
    key=None,
    solver_kwargs: dict | None = None,
):
    """A recording of the spring force of a random-threshold run, sampled at rate ``fs``.

    Sticks are closed-form ramps; each slip's samples come from one vmapped solve per
    event (the same slip as :func:`slips_from_thresholds`).

    Args:
        params, apparatus: the model the events were made with.
        events: :class:`SlipEvents` of :func:`random_threshold_slips` (concrete values).
        fs: sampling rate, Hz (> 0).
        t_end: end of the recording, s (default: the last re-stick; clipped to it).
        noise: standard deviation of added Gaussian noise, in M g (>= 0).
        key: ``jax.random`` key for the noise (required when noise > 0).
        solver_kwargs: solver settings (as in :func:`slips_from_thresholds`).

    Returns:
        (t, F): numpy arrays of times (s, from 0) and F = k δx/(M g).
    """
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs = {fs!r} Hz is invalid: expected a finite rate > 0 (Hz)")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise = {noise!r} Mg is invalid: expected a finite value >= 0 (Mg)")
    if noise > 0 and key is None:
        raise ValueError("noise > 0 needs a jax.random key (key=...)")
    onset = np.asarray(events.t_onset, float)
    slip = np.asarray(events.slip_duration, float)
    ok = np.isfinite(onset) & np.isfinite(slip)
    n_ok = int(np.argmin(ok)) if not ok.all() else ok.size  # events before the first failure
    if n_ok == 0:
        raise ValueError("no event re-stuck: there is no stick-slip recording to sample")
    onset, slip = onset[:n_ok], slip[:n_ok]
    F_onset = np.asarray(events.F_onset, float)[:n_ok]
    F_restick = np.asarray(events.F_restick, float)[:n_ok]
    last = onset[-1] + slip[-1]
    t_end = last if t_end is None else min(float(t_end), last)
    t = np.arange(0.0, t_end, 1.0 / fs)
    rate = float(apparatus.k * apparatus.V / (apparatus.M * apparatus.g))  # stick ramp, 1/s

    idx = np.searchsorted(onset, t, side="right") - 1
    F = np.where(idx < 0, rate * t, 0.0)
    j = np.clip(idx, 0, n_ok - 1)
    since = t - onset[j]
    in_slip = (idx >= 0) & (since < slip[j])
    stick = (idx >= 0) & ~in_slip
    F[stick] = F_restick[j[stick]] + rate * (since[stick] - slip[j[stick]])
    counts = np.bincount(j[in_slip], minlength=n_ok)
    K = max(int(counts.max()), 1)
    tau = np.repeat(slip[:, None], K, axis=1)  # pad with the slip end (sorted)
    first = np.zeros(n_ok, int)
    first[1:] = np.cumsum(counts)[:-1]
    col = np.arange(int(in_slip.sum())) - first[j[in_slip]]
    tau[j[in_slip], col] = since[in_slip]
    opts = _options(**_solver_defaults(solver_kwargs))
    with status_reported_checks():  # a failed solve is reported as NaN
        F_slip, _, _ = _sample_slips(
            params, apparatus, jnp.asarray(F_onset), jnp.asarray(tau), opts
        )
    F_slip = np.asarray(F_slip)
    F[in_slip] = F_slip[j[in_slip], col]
    if noise > 0:
        F = F + noise * np.asarray(jax.random.normal(key, F.shape, float))
    return t, F


def _solver_defaults(kwargs):
    out = dict(
        solver=diffrax.Dopri5(),
        rtol=1e-10,
        atol=1e-12,
        max_steps=4096,
        max_segments=24,
        adjoint=diffrax.RecursiveCheckpointAdjoint(),
    )
    out.update(kwargs or {})
    return out


@filter_jit
def _sample_slips(params, apparatus, F_onset, tau, opts):
    return jax.vmap(lambda f, ts: _threshold_slip_force(params, apparatus, f, ts, opts))(
        F_onset, tau
    )
