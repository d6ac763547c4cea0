"""Event-conditioned fit: α, b, F0 from the slips of irregular stick-slip recordings.

A periodic limit cycle cannot follow an irregular recording (it drifts out of phase within
a few cycles). Here each recorded slip is compared with the model slip that starts from
rest at that event's own threshold (``granfric.threshold_slip_force``; the random-threshold
model of ``granfric.random_threshold_slips``):

    F_model(t) = slip from rest at F_onset,i = F0 + F1_i, aligned at t_onset,i + δt_i,

on a window from a little before the onset to a little after the re-stick (the stick
ramps on both sides are part of the model). Parameters:

- shared by every event of every recording: log α, log b, log F0 (the free ones; n and
  the others fixed);
- per event (nuisances): log F1_i and the onset shift δt_i = D_i tanh(u_i), bounded by
  the window margin D_i = ``WINDOW_MARGIN`` × the catalogued slip duration (a larger shift
  would put the model's onset outside the window, where nothing pins it) and started at
  the catalogued onset (u_i = 0). F_onset = F0 + F1_i is pinned by the recorded force at
  the onset; given it, the event's size (how far the force falls, F_onset − F_restick ≈
  2 F1_i) pins F1_i, so F0 is identifiable from the event sizes. F1_i is parametrised
  by its logarithm so that no step of the optimiser can make a threshold fall below F0.

With ``random_F0`` each event also has its own dynamic level: it slides against
F0_i + F1_i (1 − θ) + b ẋ and starts at F0_i + F1_i, log F0_i is a third nuisance (started
halfway between the event's onset and re-stick forces) and F0 is not shared; the result
summarises the levels as it does the thresholds (``level``). Real recordings need it: their
slips swing about levels that differ from slip to slip (docs/event-fit.md).

The nuisances are *fitted jointly* with the shared parameters, not profiled: each
Levenberg–Marquardt step solves the full normal equations through their block-arrow
structure (2 or 3 columns per event coupled only to the shared ones; the Schur complement,
as in bundle adjustment), which costs O(events) and gives the step a profile would give to
first order, without an inner optimisation per event. The shared parameters' covariance
is the marginal one (the Schur complement's inverse), so it carries the nuisances'
uncertainty; it goes through ``fitting._uncertainty.gauss_newton`` for the stderr,
identifiability and correlations, like ``granfric fit``.

Weights and robustness: residuals are (model − data)/σ_rec with σ_rec the recording's
noise (1.4826·median|ΔF|/√2 over its samples), then Huber-transformed
(``fitting._model.huber_residual``) at ``HUBER_C`` times the robust residual scale, so
impulsive spikes do not pull the fit. The threshold distribution is summarised from the
fitted F1_i: their mean and standard deviation (with the per-event estimation variance
subtracted), each with its standard error.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time
from collections.abc import Mapping, Sequence

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import granfric as gf
from granfric import _cache as gf_cache
from granfric import _compile as gf_compile
from granfric import _exported as gf_exported
from granfric._checks import each_point, status_reported_checks
from granfric._exact import SolverOptions
from granfric._random_threshold import _threshold_slip_force

from ._optimise import HUBER_C, LM_RTOL
from ._residuals import PENALTY
from ._residuals._base import huber_residual
from ._uncertainty import gauss_newton

#: Shared parameters an event fit may free, in θ order.
EVENT_PARAM_NAMES = ("alpha", "b", "F0", "n")
EVENT_PARAM_UNITS = {"alpha": "1/s", "b": "kg/s", "F0": "Mg", "n": ""}
DEFAULT_EVENT_FREE = ("alpha", "b", "F0")
#: Each window extends this fraction of the slip duration before the onset and after the
#: re-stick (stick ramps on both sides pin the alignment and the re-stick force).
WINDOW_MARGIN = 0.25
#: Start of α and b when not given: the paper's values in its dimensionless units
#: (α √(M/k) = 1.32, b/√(M k) = 0.32), so a start suits any rig.
START_ALPHA_TILDE = 1.32
START_B_TILDE = 0.32
#: Tolerance of "the recorded slip re-stuck", in units of V, for the posterior's
#: likelihood (``_evaluate`` with ``slide_on``): a model slip that does not re-stick has a
#: smallest velocity v_min > 0 after its fastest, weighted as a residual v_min / this.
RESTICK_VELOCITY_SD = 0.1
#: |F/(M g)| beyond which a recording is rejected: no friction force is a thousand weights.
ABSURD_FORCE = 1e3


@dataclasses.dataclass(frozen=True)
class Recording:
    """One force recording: t (s, increasing), F = k δx/(M g), and the apparatus."""

    t: np.ndarray
    F: np.ndarray
    k: float
    M: float
    V: float
    g: float = 9.81
    name: str = "recording"


def as_recording(obj, g: float = 9.81, name: str | None = None) -> Recording:
    """A :class:`Recording` from a ``fitting.Curve`` of kind force_series (x = t, y = F),
    a mapping with keys t, F, k, M, V (g optional), or a Recording."""
    if isinstance(obj, Recording):
        return obj
    if hasattr(obj, "kind") and hasattr(obj, "x"):
        if obj.kind != "force_series":
            raise ValueError(f"{obj.file}: an event fit needs a force_series, got {obj.kind}")
        rec = dict(t=obj.x, F=obj.y, k=obj.k, M=obj.M, V=obj.V, g=g, name=obj.file)
    elif isinstance(obj, Mapping):
        missing = [key for key in ("t", "F", "k", "M", "V") if key not in obj]
        if missing:
            raise ValueError(f"recording {name or ''}: missing {', '.join(missing)}")
        rec = dict(t=obj["t"], F=obj["F"], k=obj["k"], M=obj["M"], V=obj["V"])
        rec.update(g=float(obj.get("g", g)), name=str(obj.get("name", name or "recording")))
    else:
        raise TypeError(f"cannot read a recording from {type(obj).__name__}")
    t = np.asarray(rec["t"], float)
    F = np.asarray(rec["F"], float)
    label = rec["name"]
    if t.ndim != 1 or t.shape != F.shape or t.size < 3:
        raise ValueError(f"{label}: t and F must be 1-D arrays of one length >= 3")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(F))):
        raise ValueError(f"{label}: t and F must be finite (found NaN or inf)")
    big = np.abs(F) > ABSURD_FORCE
    if np.any(big):
        i = int(np.argmax(big))
        raise ValueError(
            f"{label}: F/(M g) = {F[i]!r} at t = {t[i]!r} s is absurd: expected |F| < "
            f"{ABSURD_FORCE:g} plate weights"
        )
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"{label}: times must increase strictly (t[{i + 1}] <= t[{i}])")
    for key in ("k", "M", "V", "g"):
        value = float(rec[key]) if rec[key] is not None else math.nan
        if not (math.isfinite(value) and value > 0):
            raise ValueError(
                f"{label}: {key} = {rec[key]!r} is invalid: expected a finite value > 0"
            )
        rec[key] = value
    return Recording(t=t, F=F, k=rec["k"], M=rec["M"], V=rec["V"], g=rec["g"], name=label)


def shared_free(free, random_F0: bool) -> tuple[str, ...]:
    """The shared parameters fitted of ``free``: with ``random_F0`` each event has its own
    level F0_i (a nuisance like F1_i), so F0 is not shared."""
    return tuple(n for n in free if not (random_F0 and n == "F0"))


def _windows_of(events) -> dict:
    """t_onset, t_restick, F_onset arrays from a list of event dicts or a dict of arrays."""
    if isinstance(events, Mapping):
        get = {key: np.asarray(events[key], float) for key in ("t_onset", "t_restick", "F_onset")}
    else:
        events = list(events)
        get = {
            key: np.array([float(e[key]) for e in events], float)
            for key in ("t_onset", "t_restick", "F_onset")
        }
    return get


def noise_scale(F) -> float:
    """Robust noise sd of a sampled signal: 1.4826 median|ΔF| / √2 (spikes barely move it)."""
    d = np.diff(np.asarray(F, float))
    s = 1.4826 * float(np.median(np.abs(d))) / math.sqrt(2.0)
    floor = 1e-9 * (float(np.ptp(F)) or 1.0)
    return max(s, floor)


class EventProblem:
    """The slips of one or more recordings as one residual function of θ.

    θ = [log p for the free shared parameters] + [log F1_i, u_i for each event], the
    onset shift δt_i = D_i tanh(u_i) with D_i = ``WINDOW_MARGIN`` × catalogued slip
    duration.

    Args:
        recordings: sequence of recordings (see :func:`as_recording`).
        events: per recording, its events: a list of dicts or a dict of arrays with
            ``t_onset``, ``t_restick`` (s) and ``F_onset`` (M g), e.g. from the catalogue.
        free: shared parameters to fit (from alpha, b, F0, n).
        init: start (and fixed) values of alpha, b, F0, n.
        g: gravity for recordings that do not state it.
        pad_to: pad every window to at least this many samples (problems of one shape
            share one compilation).
        random_F0: a dynamic level F0_i per event (a third nuisance, log F0_i, after log
            F1_i and u_i) instead of a shared F0; "F0" is then dropped from ``free``, and
            ``init`` F0 is only the fallback start of a level.
    """

    def __init__(
        self,
        recordings,
        events,
        free=DEFAULT_EVENT_FREE,
        init=None,
        *,
        g=9.81,
        pad_to=None,
        random_F0=False,
    ):
        recs = [as_recording(r, g=g) for r in recordings]
        events = list(events)
        if len(events) != len(recs):
            raise ValueError(f"got {len(recs)} recordings but {len(events)} event lists")
        free = tuple(free)
        bad = [n for n in free if n not in EVENT_PARAM_NAMES]
        if bad or not free or len(set(free)) != len(free):
            raise ValueError(
                f"free parameters must be distinct names from {', '.join(EVENT_PARAM_NAMES)}; "
                f"got {','.join(free) or 'none'}"
            )
        self.random_F0 = bool(random_F0)
        free = shared_free(free, self.random_F0)
        if not free:
            raise ValueError("with random_F0 some shared parameter other than F0 must be free")
        #: per-event parameters: log F1_i, u_i (and log F0_i with random_F0)
        self.n_per_event = 3 if self.random_F0 else 2
        self.recordings, self.free = recs, free
        self.sigma = np.array([noise_scale(r.F) for r in recs])

        # Windows around each event, padded to one length K.
        rows, skipped = [], []
        for ir, (rec, ev) in enumerate(zip(recs, events, strict=True)):
            w = _windows_of(ev)
            for j in range(w["t_onset"].size):
                t_on, t_rs, F_on = w["t_onset"][j], w["t_restick"][j], w["F_onset"][j]
                if not (np.isfinite(t_on) and np.isfinite(t_rs) and np.isfinite(F_on)):
                    skipped.append((ir, j, "non-finite onset, re-stick or onset force"))
                    continue
                if not t_rs > t_on:
                    skipped.append((ir, j, "re-stick not after the onset"))
                    continue
                margin = WINDOW_MARGIN * (t_rs - t_on)
                lo, hi = np.searchsorted(rec.t, [t_on - margin, t_rs + margin])
                if lo == 0 or hi >= rec.t.size or hi - lo < 5:
                    skipped.append((ir, j, "window outside the recording or under 5 samples"))
                    continue
                rows.append((ir, j, lo, hi, t_on, t_rs, F_on))
        if not rows:
            raise ValueError("no usable slip event to fit (every window was skipped)")
        self.skipped = skipped
        E = len(rows)
        K = max(hi - lo for _, _, lo, hi, *_ in rows)
        if pad_to is not None:
            K = max(K, int(pad_to))
        self.n_events, self.K = E, K
        self.event_recording = np.array([r[0] for r in rows], int)
        self.event_index = np.array([r[1] for r in rows], int)
        self.t_onset0 = np.array([r[4] for r in rows])
        self.t_restick0 = np.array([r[5] for r in rows])
        self.F_onset0 = np.array([r[6] for r in rows])
        self.tau = np.zeros((E, K))
        self.y = np.zeros((E, K))
        self.mask = np.zeros((E, K), bool)
        for e, (ir, _, lo, hi, t_on, _, _) in enumerate(rows):
            rec, n = recs[ir], hi - lo
            self.tau[e, :n] = rec.t[lo:hi] - t_on
            self.tau[e, n:] = self.tau[e, n - 1]  # padding repeats the last time (sorted)
            self.y[e, :n] = rec.F[lo:hi]
            self.mask[e, :n] = True
        self.weight = 1.0 / self.sigma[self.event_recording]
        app = {
            key: np.array([getattr(recs[i], key) for i in self.event_recording]) for key in "kMVg"
        }
        self.app = app
        self.t0 = np.sqrt(app["M"] / app["k"])
        self.shift_max = WINDOW_MARGIN * (self.t_restick0 - self.t_onset0)
        self.n_points = int(self.mask.sum())

        # Start: α, b from the paper's dimensionless values on the first recording's rig,
        # F0 halfway between the onset and re-stick forces (the slip swings about F0).
        r0 = recs[int(self.event_recording[0])]
        t0 = math.sqrt(r0.M / r0.k)
        start = dict(
            alpha=START_ALPHA_TILDE / t0,
            b=START_B_TILDE * math.sqrt(r0.M * r0.k),
            F0=math.nan,
            n=2.0,
        )
        F_restick_data = np.array(
            [np.interp(t_rs, recs[ir].t, recs[ir].F) for ir, _, _, _, _, t_rs, _ in rows]
        )
        start["F0"] = float(np.median(0.5 * (self.F_onset0 + F_restick_data)))
        for name, value in (init or {}).items():
            if name not in EVENT_PARAM_NAMES:
                raise ValueError(f"unknown parameter {name!r} in init; known: {EVENT_PARAM_NAMES}")
            value = float(value)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"init {name} = {value!r} is invalid: expected a finite value > 0")
            start[name] = value
        if not (math.isfinite(start["F0"]) and start["F0"] > 0):
            raise ValueError(
                f"the events' onset and re-stick forces give F0 = {start['F0']!r} Mg as a start, "
                "expected a finite value > 0: check the recording, or pass init F0"
            )
        self.start = start
        # with random_F0, each level starts halfway between its own onset and re-stick forces
        F0_start = 0.5 * (self.F_onset0 + F_restick_data) if self.random_F0 else start["F0"]
        F0_start = np.where(np.asarray(F0_start) > 0, F0_start, start["F0"]) * np.ones(E)
        F1_start = np.maximum(self.F_onset0 - F0_start, 0.05 * np.abs(F0_start) + 1e-6)
        per_event = [np.log(F1_start), np.zeros(E)] + ([np.log(F0_start)] if self.random_F0 else [])
        self.theta0 = np.concatenate(
            [np.log([start[n] for n in free]), np.stack(per_event, 1).ravel()]
        )
        self.n_free = len(free)
        self._build()

    # ------------------------------------------------------------------ model (JAX)
    def _build(self):
        # How the slips are laid out (_evaluate; benchmarks/bench_event_map.py). One
        # recording's slips (one rig) take much the same steps, and there one vmapped batch
        # is the faster: 40 catalogued slips of one synthetic recording were fitted in
        # 9.4-9.8 s vmapped against 12.3-13.7 s one by one. Across recordings the lockstep
        # costs more than the batch saves, and every window is padded to the longest of
        # all. The least-squares fit (tens of evaluations) then solves every slip one after
        # another on CPU: one vmapped run per recording evaluates faster (32-51 against
        # 77-78 ms on the 16 slips of data/colas2019) but compiles a copy of the model per
        # run, and the fit took 27-35 against 13-15 s. The posterior's likelihood
        # (thousands of evaluations) takes the runs (``_groups``): there a leapfrog step
        # took 176-283 against 392-416 ms, its first compilation 26-33 against 10-17 s.
        self._fit_vmapped = np.unique(self.event_recording).size == 1 or not gf_compile.on_cpu()
        self._groups = self._runs_by_recording()
        self._args = dict(
            tau_mask=jnp.asarray(self.mask),
            weight=jnp.asarray(self.weight),
            app={key: jnp.asarray(v) for key, v in self.app.items()},
            shift_max=jnp.asarray(self.shift_max),
            start=jnp.asarray([self.start[n] for n in EVENT_PARAM_NAMES]),
        )

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, theta, scale=math.inf, tau=None):
        """(r, J_shared, J_event, ok, F_model, slip_duration) as numpy arrays: weighted
        (Huber-transformed) residuals (E, K), their Jacobian blocks (E, K, nf) and
        (E, K, n_per_event), per-event success, the model force (E, K) at ``tau`` (default:
        the data's times since each catalogued onset) and model slip durations (s)."""
        tau = self.tau if tau is None else np.asarray(tau, float)
        a = self._args
        # The slip solver's runtime checks are traced off (as in granfric's own solvers): a
        # point where the model is undefined gives non-finite values, which the fit rejects,
        # instead of an error raised from inside the compiled program.
        with status_reported_checks():
            out = self._call(a, theta, scale, tau)
        return tuple(np.asarray(x) for x in out)

    def _runs_by_recording(self):
        """The posterior's runs of events (``_evaluate``'s ``groups``, at the data's times):
        on CPU one per recording, (first event, end, longest window of the recording's
        events); elsewhere one of all events (None)."""
        if not gf_compile.on_cpu():
            return None
        rec = self.event_recording
        starts = np.flatnonzero(np.r_[True, rec[1:] != rec[:-1]])
        ends = np.r_[starts[1:], rec.size]
        return tuple(
            (int(lo), int(hi), int(self.mask[lo:hi].sum(axis=1).max()))
            for lo, hi in zip(starts, ends, strict=True)
        )

    def _data(self, a=None, tau=None):
        """``_evaluate``'s data arguments after θ and the Huber scale: (τ, y, τ mask,
        weights, rig, onset-shift bounds, start), from ``a`` (default ``_args``) at ``tau``
        (default: the data's times)."""
        a = self._args if a is None else a
        tau = self.tau if tau is None else tau
        return (
            jnp.asarray(tau),
            jnp.asarray(self.y),
            a["tau_mask"],
            a["weight"],
            a["app"],
            a["shift_max"],
            a["start"],
        )

    def _call(self, a, theta, scale, tau, vmap_events=None, groups=None):
        """``_evaluate`` of the fit at ``tau``; by default in the fit's layout (one run of
        every slip at full width, vmapped or one after another: ``_build``)."""
        if vmap_events is None:
            vmap_events = self._fit_vmapped
        args = (jnp.asarray(theta), jnp.asarray(float(scale)), *self._data(a, tau))
        statics = dict(
            free=self.free, random_F0=self.random_F0, vmap_events=vmap_events, groups=groups
        )
        return _model_program(args, statics)(*args)

    def residuals(self, theta, scale=math.inf):
        r, _, _, ok, _, _ = self.evaluate(theta, scale)
        return r, ok

    def blocks(self, theta, scale=math.inf):
        r, Jg, Je, ok, _, _ = self.evaluate(theta, scale)
        return r, Jg, Je, ok

    def model(self, theta, tau_grid=None):
        """Model force (E, K) at times since each event's catalogued onset (default: the
        data's) and slip durations (s) per event."""
        _, _, _, _, F, T = self.evaluate(theta, math.inf, tau_grid)
        return F, T

    def shared_values(self, theta) -> dict:
        values = dict(self.start)
        for j, name in enumerate(self.free):
            values[name] = float(np.exp(theta[j]))
        return values

    def event_values(self, theta) -> dict:
        e = np.asarray(theta[self.n_free :]).reshape(-1, self.n_per_event)
        F1_i = np.exp(e[:, 0])
        if self.random_F0:
            F0_i = np.exp(e[:, 2])
        else:
            F0_i = np.full(F1_i.shape, self.shared_values(theta)["F0"])
        return dict(
            F1_i=F1_i,
            F0_i=F0_i,
            F_onset=F0_i + F1_i,
            t_onset=self.t_onset0 + self.shift_max * np.tanh(e[:, 1]),
        )


def _model_program(args, statics):
    """The event model (``_evaluate`` at the least-squares fit's tolerances, ``statics``:
    free, random_F0, vmap_events, groups) as a function of ``args`` (θ, Huber scale, then
    ``EventProblem._data``).

    With the compilation cache on (``granfric.enable_compilation_cache``, as the command
    line has it), its trace is kept on disk too (``granfric._exported``): a later process
    with the same layout and shapes neither traces nor compiles it. Tracing the model
    through the slip solver and its forward-mode Jacobian took most of a warm
    ``granfric fit --events`` (``python benchmarks/bench_event_fit.py --warm``). With the
    cache off (or called inside a transformation, on tracers) it is ``_evaluate`` itself."""
    leaves = jax.tree.leaves(args)
    if gf_cache.active_cache_dir() is None or any(isinstance(x, jax.core.Tracer) for x in leaves):
        return functools.partial(_evaluate, **statics)
    shapes = tuple((tuple(x.shape), str(x.dtype)) for x in leaves)
    key = repr((sorted(statics.items()), jax.tree.structure(args), shapes))
    return gf_exported.exported_jit(
        functools.partial(_evaluate.__wrapped__, **statics), args, key, "event-model"
    )


@gf_compile.jit(static_argnames=("free", "slide_on", "random_F0", "vmap_events", "groups"))
def _evaluate(
    theta,
    scale,
    tau,
    y,
    mask,
    weight,
    app,
    shift_max,
    start,
    rtol=SolverOptions.rtol,
    atol=SolverOptions.atol,
    *,
    free,
    slide_on=False,
    random_F0=False,
    vmap_events=True,
    groups=None,
):
    """Residuals, their Jacobian blocks, model force and slip durations of every event,
    in one compiled function (module level: problems of one shape share it). A
    trial step pays for the Jacobian too, cheaper than a second compilation of the model
    (tens of seconds on 2 cores).

    ``ok`` says the model slip re-stuck and its force is finite; a slip that did not gets
    the residual ``PENALTY`` — unless ``slide_on``, where its force is the sliding
    continuation (``_threshold_slip_force``), continuous across the re-stick boundary, and
    ``ok`` says only that the force is defined (the posterior's likelihood); each event's
    residuals then end with one more, its re-stick residual: the model slip's smallest
    velocity after its fastest (0 when it re-sticks; ``_threshold_slip_force``) over
    ``RESTICK_VELOCITY_SD``, so r and the Jacobian blocks have K + 1 columns. With
    ``random_F0`` each event's parameters end with log F0_i, its own dynamic level.
    ``rtol``, ``atol``: the slip solver's dimensionless tolerances, arguments of the
    compiled program (the least-squares fit keeps granfric's defaults; the posterior passes
    ``fitting._event_posterior.SAMPLER_RTOL`` and ``SAMPLER_ATOL``).

    ``groups``: ((first event, end, width), ...), contiguous runs of events solved one
    run after another, each run's windows cut to its first ``width`` times (the rest of a
    window is padding, and its outputs are filled in as the padding's would be: residuals
    and derivatives 0, the force of the window's last time); default one run of all events
    at full width. Within a run the events are vmapped (``vmap_events``) or solved one
    after another in a ``lax.map`` (False). Vmapped, the events' adaptive solves run in
    lockstep (every while loop takes the steps of its slowest event, and each step carries
    every event's state), which pays within one recording, whose slips are alike, and
    costs more than batching saves across recordings, each of whose windows were padded to
    the longest of all: ``EventProblem`` chooses the layouts of the fit and of the
    posterior (see there). All give the same values up to rounding
    (tests/test_event_fit.py)."""
    nf = len(free)
    opts = SolverOptions(rtol=rtol, atol=atol, adjoint=diffrax.ForwardMode())

    def shared_params(g):
        values = {name: start[i] for i, name in enumerate(EVENT_PARAM_NAMES)}
        for j, name in enumerate(free):
            values[name] = jnp.exp(g[j])
        return values

    def event_model(ge, k, M, V, grav, shift_e, tau_e):
        v = shared_params(ge[:nf])
        F0 = jnp.exp(ge[nf + 2]) if random_F0 else v["F0"]
        p = gf.FrictionParams(alpha=v["alpha"], b=v["b"], F0=F0, F1=1.0, n=v["n"])
        a = gf.Apparatus(k=k, M=M, V=V, g=grav)
        F_on = F0 + jnp.exp(ge[nf])
        tau_model = tau_e - shift_e * jnp.tanh(ge[nf + 1])
        return _threshold_slip_force(p, a, F_on, tau_model, opts, slide_on=slide_on)

    g = theta[:nf]
    e = theta[nf:].reshape(-1, 3 if random_F0 else 2)

    def one(e_i, k, M, V, grav, shift_e, tau_e, y_e, mask_e, w_e):
        def f(ge):
            out = event_model(ge, k, M, V, grav, shift_e, tau_e)
            F, T, status = out[:3]
            ok = jnp.all(jnp.isfinite(jnp.where(mask_e, F, 0.0)))
            if not slide_on:
                ok = ok & (status == 0)
            r = jnp.where(mask_e, (jnp.where(ok, F, y_e) - y_e) * w_e, 0.0)
            r = jnp.where(ok, r, jnp.where(mask_e, PENALTY, 0.0))
            r = huber_residual(r, scale)
            if slide_on:
                # the re-stick residual rides along as one more row (see docstring)
                v_min = jnp.where(ok, jnp.maximum(out[3], 0.0), 0.0)
                r = jnp.concatenate([r, (v_min / RESTICK_VELOCITY_SD)[None]])
            return r, (r, ok, F, T)

        J, (r, ok, F, T) = jax.jacfwd(f, has_aux=True)(jnp.concatenate([g, e_i]))
        return r, J[:, :nf], J[:, nf:], ok, F, T

    xs = (e, app["k"], app["M"], app["V"], app["g"], shift_max, tau, y, mask, weight)
    K = tau.shape[1]
    runs = []
    for lo, hi, width in groups or ((0, e.shape[0], K),):
        part = [x[lo:hi] for x in xs]
        part[6:9] = [x[:, :width] for x in part[6:9]]  # tau, y, mask
        out = each_point(one, *part, vmapped=vmap_events)
        runs.append(_pad_run(out, width, K))
    if len(runs) == 1:
        return runs[0]
    return tuple(jnp.concatenate(blocks) for blocks in zip(*runs, strict=True))


def _pad_run(out, width, K):
    """One run's outputs (``_evaluate``) at its windows cut to ``width`` times, back to
    ``K``: residual and Jacobian rows 0 for the cut padding, inserted after the data's rows
    (before the re-stick row of ``slide_on``), and the force that of the window's last time
    (which the padding repeats)."""
    if width == K:
        return out
    r, Jg, Je, ok, F, T = out

    def rows(x):
        zeros = jnp.zeros((x.shape[0], K - width, *x.shape[2:]), x.dtype)
        return jnp.concatenate([x[:, :width], zeros, x[:, width:]], axis=1)

    F = jnp.concatenate([F, jnp.repeat(F[:, -1:], K - width, axis=1)], axis=1)
    return rows(r), rows(Jg), rows(Je), ok, F, T


# ---------------------------------------------------------------------- optimiser
def _normal_blocks(r, Jg, Je):
    """Blocks of JᵀJ and Jᵀr for the block-arrow Jacobian (shared | per-event)."""
    Hgg = np.einsum("ekp,ekq->pq", Jg, Jg)
    Hge = np.einsum("ekp,ekq->epq", Jg, Je)  # (E, nf, n_per_event)
    Hee = np.einsum("ekp,ekq->epq", Je, Je)  # (E, n_per_event, n_per_event)
    gg = np.einsum("ekp,ek->p", Jg, r)
    ge = np.einsum("ekp,ek->ep", Je, r)
    return Hgg, Hge, Hee, gg, ge


def _schur_solve(Hgg, Hge, Hee, gg, ge, mu, dg, de):
    """Solve the damped normal equations (H + μ D²) δ = −g by the Schur complement."""
    A = Hgg + mu * np.diag(dg)
    B = Hee + mu * de[:, :, None] * np.eye(Hee.shape[-1])[None]
    Binv = np.linalg.inv(B)
    HB = np.einsum("epq,eqr->epr", Hge, Binv)  # Hge B⁻¹
    S = A - np.einsum("epq,erq->pr", HB, Hge)
    rhs = -gg + np.einsum("epq,eq->p", HB, ge)
    dgl = np.linalg.solve(S, rhs)
    de_ = -np.einsum("epq,eq->ep", Binv, ge + np.einsum("epq,p->eq", Hge, dgl))
    return dgl, de_


def _lm(problem, theta, scale, max_steps, progress):
    """Levenberg–Marquardt (Marquardt scaling, Nielsen damping) on the block-arrow
    problem; stopping rules as ``fitting._fit._run_lm``."""
    theta = np.array(theta, float)
    r, Jg, Je, ok = problem.blocks(theta, scale)
    f = 0.5 * float(np.sum(r**2))
    H = _normal_blocks(r, Jg, Je)
    dg = np.maximum(np.diag(H[0]), 1e-12)
    de = np.maximum(np.einsum("epp->ep", H[2]), 1e-12)
    mu, nu = 1e-3, 2.0
    converged, steps = False, 0
    for steps in range(1, max_steps + 1):
        Hgg, Hge, Hee, gg, ge = H
        grad = np.concatenate([gg, ge.ravel()])
        if not np.isfinite(f):
            break
        if np.max(np.abs(grad)) <= 1e-8 * (1.0 + f):
            converged = True
            break
        try:
            dgl, de_ = _schur_solve(Hgg, Hge, Hee, gg, ge, mu, dg, de)
        except np.linalg.LinAlgError:
            mu *= nu
            nu *= 2.0
            continue
        delta = np.concatenate([dgl, de_.ravel()])
        if np.max(np.abs(delta) / (1.0 + np.abs(theta))) <= LM_RTOL:
            converged = True
            break
        trial = theta + delta
        try:
            blocks_new = problem.blocks(trial, scale)
        except (ValueError, RuntimeError):
            blocks_new = None
        if blocks_new is not None and all(np.all(np.isfinite(x)) for x in blocks_new[:3]):
            f_new = 0.5 * float(np.sum(blocks_new[0] ** 2))
        else:
            # The model is undefined at the trial point (a step far outside where the slip
            # solver succeeds): rejected like a step that went uphill.
            f_new = math.inf
        Hd_g = Hgg @ dgl + np.einsum("epq,eq->p", Hge, de_)
        Hd_e = np.einsum("epq,p->eq", Hge, dgl) + np.einsum("epq,eq->ep", Hee, de_)
        predicted = -(grad @ delta + 0.5 * (dgl @ Hd_g + np.sum(de_ * Hd_e)))
        rho = (f - f_new) / predicted if predicted > 0 else -1.0
        if np.isfinite(f_new) and rho > 0:
            small = (f - f_new) <= LM_RTOL**2 * f
            theta = trial
            r, Jg, Je, ok = blocks_new
            f = 0.5 * float(np.sum(r**2))
            H = _normal_blocks(r, Jg, Je)
            dg = np.maximum(dg, np.diag(H[0]))
            de = np.maximum(de, np.einsum("epp->ep", H[2]))
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if small:
                converged = True
                break
        else:
            mu *= nu
            nu *= 2.0
            if mu > 1e16:
                break
        if progress is not None:
            progress.update(f"event fit LM iter {steps:3d}  loss {f:.6g}  damping {mu:.1e}")
    return theta, converged, steps


def _robust_scale(problem, theta):
    r, _ = problem.residuals(theta)
    r = r[problem.mask]
    r = r[np.abs(r) < PENALTY]
    return float(HUBER_C * 1.4826 * np.median(np.abs(r))) if r.size else 1.0


# ---------------------------------------------------------------------- result
@dataclasses.dataclass
class EventFitResult:
    """Outcome of :func:`fit_events` (plain Python values; SI, forces in M g).

    Attributes:
        params: every shared parameter (fitted and fixed), name -> value.
        free: names of the fitted shared parameters.
        stderr, identifiable, correlation: as in :class:`fitting.FitResult`, marginal over
            the per-event nuisances.
        threshold: F1_mean, F1_sd (estimation variance removed), their standard errors, and
            F1_sd_raw (the plain sample sd of the fitted F1_i).
        n_events: events fitted; skipped: (recording, event, reason) of those left out.
        events: per fitted event: recording index, event index, F1_i, F_onset, t_onset,
            slip_duration (model), rms residual (M g).
        converged: the optimiser's criterion was met, every residual is finite and every
            event's model slip re-stuck; message says why not.
        loss, iterations, grad_norm, n_points, curves, uncertainty, settings, theta,
        elapsed_s: as in :class:`fitting.FitResult`.
    """

    params: dict
    free: tuple
    stderr: dict
    identifiable: dict
    correlation: dict
    threshold: dict
    level: dict | None
    n_events: int
    skipped: list
    events: list
    loss: float
    converged: bool
    message: str
    iterations: int
    grad_norm: float
    n_points: int
    curves: list
    uncertainty: dict
    settings: dict
    theta: np.ndarray
    elapsed_s: float

    def as_json(self) -> dict:
        """The ``granfric fit --events --json`` object."""
        return dict(
            params={name: self.params[name] for name in self.free},
            stderr=dict(self.stderr),
            identifiable=dict(self.identifiable),
            correlation=self.correlation,
            fixed={
                k: v
                for k, v in self.params.items()
                if k not in self.free and not (k == "F0" and self.level is not None)
            },
            units=dict(EVENT_PARAM_UNITS),
            threshold=dict(self.threshold),
            level=None if self.level is None else dict(self.level),
            n_events=self.n_events,
            n_skipped=len(self.skipped),
            loss=self.loss,
            converged=self.converged,
            message=self.message,
            iterations=self.iterations,
            grad_norm=self.grad_norm,
            n_points=self.n_points,
            s2=self.uncertainty["s2"],
            curves=self.curves,
            settings=self.settings,
            elapsed_s=self.elapsed_s,
        )


def _number(x):
    """A finite float, or None (JSON has no NaN or inf)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _spread(values, var_log, name) -> dict:
    """Mean and standard deviation of per-event values (thresholds F1_i or levels F0_i),
    each with its standard error. ``var_log``: each value's estimation variance in its
    log (conditional on the shared parameters); its mean, times value², is subtracted from
    the sample variance, so what is left is the values' own spread."""
    E = values.size
    with np.errstate(all="ignore"):
        var = float(np.mean(var_log * values**2))
        sd_raw = float(np.std(values, ddof=1)) if E > 1 else math.nan
        sd = math.sqrt(max(sd_raw**2 - var, 0.0)) if E > 1 and math.isfinite(var) else math.nan
        return {
            f"{name}_mean": _number(np.mean(values)),
            f"{name}_sd": _number(sd),
            f"{name}_mean_stderr": _number(sd_raw / math.sqrt(E)) if E > 1 else None,
            f"{name}_sd_stderr": _number(sd / math.sqrt(2 * (E - 1))) if E > 1 else None,
            f"{name}_sd_raw": _number(sd_raw),
        }


class _Progress:
    def __init__(self, enabled):
        self.enabled = enabled
        self._last = 0.0

    def update(self, text, force=False):
        now = time.monotonic()
        if self.enabled and (force or now - self._last > 0.5):
            self._last = now
            sys.stderr.write("[granfric fit --events] " + text + "\n")
            sys.stderr.flush()


def fit_events(
    recordings: Sequence,
    events: Sequence,
    free: Sequence[str] = DEFAULT_EVENT_FREE,
    init: Mapping[str, float] | None = None,
    *,
    loss: str = "huber",
    max_steps: int = 100,
    g: float = 9.81,
    progress: bool = False,
    problem: EventProblem | None = None,
    random_F0: bool = False,
) -> EventFitResult:
    """Fit α, b, F0 (shared) to the slips of recordings, each slip from its own threshold.

    Args:
        recordings: force recordings (``fitting.Curve`` of kind force_series, mappings with
            t, F, k, M, V[, g], or :class:`Recording`).
        events: per recording, its slip events (list of dicts or dict of arrays) with
            ``t_onset``, ``t_restick`` (s) and ``F_onset`` (M g), e.g. the catalogue's.
        free: shared parameters to fit (default α, b, F0; n may be added).
        init: start values (default: α, b from the paper's dimensionless values on the
            first recording's rig, F0 from the onset and re-stick forces, n = 2).
        loss: "huber" (default; spikes) or "l2".
        max_steps: Levenberg–Marquardt iteration limit per pass.
        g: gravity for recordings that do not state it, m/s².
        progress: progress lines on stderr.
        problem: a prebuilt :class:`EventProblem` (reuses its compiled functions).
        random_F0: give each event its own dynamic level F0_i (fitted like F1_i) instead of
            one shared F0; ``params["F0"]`` is then their mean and ``level`` their spread.

    Returns:
        :class:`EventFitResult`.
    """
    t_begin = time.monotonic()
    if loss not in ("l2", "huber"):
        raise ValueError(f"loss must be 'l2' or 'huber', got {loss!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    if problem is None:
        problem = EventProblem(recordings, events, free, init, g=g, random_F0=random_F0)
    bar = _Progress(progress)
    bar.update(f"{problem.n_events} events, {problem.n_points} samples: compiling", force=True)
    theta = problem.theta0.copy()
    r0, _ = problem.residuals(theta)
    if not np.all(np.isfinite(r0)):
        raise ValueError("the recordings give non-finite residuals at the start (check the data)")
    scale = math.inf
    theta, converged, steps = _lm(problem, theta, scale, max_steps, bar)
    total = steps
    if loss == "huber":
        # Second pass at the Huber scale of the first pass's residuals.
        scale = _robust_scale(problem, theta)
        theta, converged, steps = _lm(problem, theta, scale, max_steps, bar)
        total += steps

    r, Jg, Je, ok = problem.blocks(theta, scale)
    finite = bool(np.all(np.isfinite(r)) and np.all(np.isfinite(Jg)) and np.all(np.isfinite(Je)))
    Hgg, Hge, Hee, gg, ge = _normal_blocks(np.nan_to_num(r), np.nan_to_num(Jg), np.nan_to_num(Je))
    grad_norm = float(np.max(np.abs(np.concatenate([gg, ge.ravel()]))))
    value = 0.5 * float(np.sum(np.nan_to_num(r, nan=np.inf) ** 2))
    F_model, T_model = problem.model(theta)
    n_bad = int(np.sum(~ok))
    messages = []
    if not finite:
        messages.append("non-finite residuals or Jacobian at the optimum")
    if n_bad:
        messages.append(f"{n_bad} of {problem.n_events} model slips did not re-stick or failed")
    if not converged:
        messages.append(f"the optimiser stopped without meeting its criterion ({total} iterations)")
    converged = converged and finite and n_bad == 0

    # Marginal covariance of the shared parameters: s² S⁻¹, S the Schur complement of JᵀJ.
    E, nf = problem.n_events, problem.n_free
    dof = max(problem.n_points - nf - problem.n_per_event * E, 1)
    s2 = float(np.sum(np.nan_to_num(r) ** 2)) / dof
    Hee_inv = np.linalg.pinv(Hee)
    S = Hgg - np.einsum("epq,eqr,esr->ps", Hge, Hee_inv, Hge)
    lam, vec = np.linalg.eigh(0.5 * (S + S.T))
    J_eff = (np.sqrt(np.maximum(lam, 0.0))[:, None] * vec.T) / math.sqrt(max(s2, 1e-300))
    values = problem.shared_values(theta)
    unc = gauss_newton(
        J_eff, np.zeros(nf), problem.free, [values[n] for n in problem.free], nf, sigma_known=True
    )
    unc["s2"], unc["dof"] = s2, dof

    ev = problem.event_values(theta)
    F1_i = ev["F1_i"]
    threshold = _spread(F1_i, s2 * Hee_inv[:, 0, 0], "F1")
    level = None
    if problem.random_F0:  # the same summary of the per-event levels F0_i
        level = _spread(ev["F0_i"], s2 * Hee_inv[:, 2, 2], "F0")
        values["F0"] = float(np.mean(ev["F0_i"]))

    with np.errstate(all="ignore"):  # garbage in gives inf here; reported as None
        raw = np.where(problem.mask, F_model - problem.y, 0.0)
        per_event_rms = np.sqrt(np.sum(raw**2, 1) / problem.mask.sum(1))
        curves = []
        for i, rec in enumerate(problem.recordings):
            sel = problem.event_recording == i
            m = problem.mask[sel]
            rr = raw[sel][m]
            curves.append(
                dict(
                    file=rec.name,
                    kind="force_series",
                    n_events=int(sel.sum()),
                    n=int(m.sum()),
                    rms=_number(np.sqrt(np.mean(rr**2))),
                    rms_weighted=_number(np.sqrt(np.mean((rr / problem.sigma[i]) ** 2))),
                    noise_sigma=float(problem.sigma[i]),
                    y_unit="Mg",
                )
            )
    events_out = [
        dict(
            recording=int(problem.event_recording[e]),
            event=int(problem.event_index[e]),
            F1_i=_number(F1_i[e]),
            F0_i=_number(ev["F0_i"][e]),
            F_onset=_number(ev["F_onset"][e]),
            t_onset=_number(ev["t_onset"][e]),
            slip_duration=_number(T_model[e]) if ok[e] else None,
            rms=_number(per_event_rms[e]),
        )
        for e in range(E)
    ]
    settings = dict(
        loss=loss,
        huber_scale=None if loss == "l2" else float(scale),
        init=dict(problem.start),
        free=list(problem.free),
        random_F0=problem.random_F0,
        max_steps=max_steps,
        window_margin=WINDOW_MARGIN,
    )
    bar.update(f"done: loss {value:.6g}, converged {converged}", force=True)
    return EventFitResult(
        params=values,
        free=tuple(problem.free),
        stderr=unc["stderr"],
        identifiable=unc["identifiable"],
        correlation=unc["correlation"],
        threshold=threshold,
        level=level,
        n_events=E,
        skipped=[dict(recording=i, event=j, reason=why) for i, j, why in problem.skipped],
        events=events_out,
        loss=value if math.isfinite(value) else None,
        converged=bool(converged),
        message="; ".join(messages) if messages else "converged",
        iterations=total,
        grad_norm=_number(grad_norm),
        n_points=problem.n_points,
        curves=curves,
        uncertainty=unc,
        settings=settings,
        theta=theta,
        elapsed_s=time.monotonic() - t_begin,
    )


# ---------------------------------------------------------------------- datasets, figures
def select_events(n: int, max_events: int | None, seed: int, index: int) -> np.ndarray:
    """Indices (in time order) of at most ``max_events`` of ``n`` events: all of them if
    there are no more, else a draw without replacement by
    ``numpy.random.default_rng(seed + index)`` (``index``: the recording's position in its
    dataset, so each recording gets its own reproducible draw)."""
    if max_events is None or n <= max_events:
        return np.arange(n)
    if max_events < 1:
        raise ValueError(f"max_events must be >= 1, got {max_events}")
    rng = np.random.default_rng(seed + index)
    return np.sort(rng.choice(n, size=max_events, replace=False))


def dataset_recordings(
    dataset,
    *,
    quality: str = "ok",
    progress: bool = False,
    curves: Sequence[str] | None = None,
    max_events: int | None = None,
    seed: int = 0,
):
    """Recordings and catalogued events of every force or deflection series of a dataset.

    Each series is catalogued by :func:`fitting.catalogue_events`; events whose quality is
    not ``quality`` ("ok": the onset and re-stick were found on real stick ramps) are left
    out (pass ``quality=None`` to keep every complete event). ``curves`` restricts to the
    named files; ``max_events`` keeps at most that many events per recording, chosen by
    :func:`select_events` with ``seed`` (the cost of a fit grows with events × the longest
    window).

    Returns:
        (recordings, events, catalogues): lists, one entry per series with events.
    """
    from ._recordings._catalogue import catalogue_events

    if curves is not None:
        known = [c.file for c in dataset.curves]
        missing = [name for name in curves if name not in known]
        if missing:
            raise ValueError(
                f"no curve {missing[0]!r} in the dataset; its curves: {', '.join(known)}"
            )
    recordings, events, catalogues = [], [], []
    for index, curve in enumerate(dataset.curves):
        if curve.kind not in ("force_series", "deflection_series"):
            continue
        if curves is not None and curve.file not in curves:
            continue
        cat = catalogue_events(curve, g=dataset.g)
        if progress:
            sys.stderr.write(f"[granfric fit --events] {curve.file}: {len(cat)} events\n")
        ev = cat.events
        keep = np.ones(len(cat), bool)
        if quality is not None:
            keep = np.asarray(ev["quality"]) == quality
        if not keep.any():
            continue
        chosen = np.flatnonzero(keep)[select_events(int(keep.sum()), max_events, seed, index)]
        keep = np.zeros(len(cat), bool)
        keep[chosen] = True
        F = curve.y if curve.kind == "force_series" else curve.k * curve.y / (curve.M * dataset.g)
        recordings.append(
            Recording(t=curve.x, F=F, k=curve.k, M=curve.M, V=curve.V, g=dataset.g, name=curve.file)
        )
        events.append(
            {key: np.asarray(ev[key])[keep] for key in ("t_onset", "t_restick", "F_onset")}
        )
        catalogues.append(cat)
    if not recordings:
        raise ValueError(
            "no slip event to fit: the dataset has no force_series or deflection_series with "
            f"catalogued events of quality {quality!r}"
        )
    return recordings, events, catalogues


def plot_event_fit(problem: EventProblem, result: EventFitResult, n_sample: int = 6) -> bytes:
    """PNG bytes: recorded against model slips for a sample of events, and the
    distribution of the weighted residuals (model − data)/σ_noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    E, K = problem.n_events, problem.K
    lo, hi = problem.tau[:, 0], np.max(np.where(problem.mask, problem.tau, -np.inf), axis=1)
    grid = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, K)[None, :]
    F_grid, _ = problem.model(result.theta, grid)
    F_data, _ = problem.model(result.theta)
    picks = np.unique(np.linspace(0, E - 1, min(n_sample, E)).round().astype(int))
    fig = plt.figure(figsize=(12, 5.5))
    gs = fig.add_gridspec(2, 4)
    for n, e in enumerate(picks[:6]):
        ax = fig.add_subplot(gs[n // 3, n % 3])
        m = problem.mask[e]
        ax.plot(
            problem.tau[e, m] * 1e3, problem.y[e, m], ".", ms=2.5, color="0.35", label="recorded"
        )
        ax.plot(grid[e] * 1e3, F_grid[e], "-", lw=1.2, color="C3", label="model")
        rec = problem.recordings[int(problem.event_recording[e])]
        ax.set_title(f"{rec.name} event {int(problem.event_index[e])}", fontsize=8)
        ax.set_xlabel("time since catalogued onset (ms)", fontsize=8)
        ax.set_ylabel("spring force k δx / (M g)", fontsize=8)
        ax.tick_params(labelsize=7)
        if n == 0:
            ax.legend(fontsize=7)
    ax = fig.add_subplot(gs[:, 3])
    with np.errstate(all="ignore"):
        r = ((F_data - problem.y) * problem.weight[:, None])[problem.mask]
    r = r[np.isfinite(r)]
    edges = np.linspace(-6, 6, 61)
    ax.hist(
        np.clip(r, -6, 6), bins=edges, density=True, color="0.6", label="residuals (clipped ±6)"
    )
    x = np.linspace(-6, 6, 200)
    ax.plot(x, np.exp(-0.5 * x**2) / math.sqrt(2 * math.pi), "C0-", lw=1, label="unit normal")
    ax.set_yscale("log")
    ax.set_ylim(1e-5, 1)
    ax.set_xlabel("(model − recorded) / noise sd", fontsize=8)
    ax.set_ylabel("probability density", fontsize=8)
    ax.set_title(f"{E} events, {r.size} samples", fontsize=8)
    ax.legend(fontsize=7)
    p, th, lv = result.params, result.threshold, result.level
    level = (
        f"F0 = {p['F0']:.4g}"
        if lv is None
        else f"F0_i mean {lv['F0_mean'] or 0:.4g}, sd {lv['F0_sd'] or 0:.3g}"
    )
    fig.suptitle(
        f"event fit: α = {p['alpha']:.4g} 1/s, b = {p['b']:.4g} kg/s, {level}; "
        f"F1_i mean {th['F1_mean'] or 0:.3g}, sd {th['F1_sd'] or 0:.3g} (M g)",
        fontsize=9,
    )
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def write_event_report(out_dir, problem, result, dataset_path, *, force=False):
    """report.json, provenance.json and event_fit.png in ``out_dir`` (refuses a non-empty
    directory unless ``force``)."""
    from ._report import write_report_files

    report = result.as_json()
    report["plots"] = ["event_fit.png"]
    report["events"] = result.events
    report["skipped"] = result.skipped
    plots = {"event_fit.png": plot_event_fit(problem, result)}
    return write_report_files(out_dir, report, plots, dataset_path, result, force=force)


def table(result: EventFitResult) -> str:
    """Readable summary of an event fit."""
    lines = [
        f"granfric fit --events: {result.n_events} events, {result.n_points} samples, "
        f"loss {result.settings['loss']}",
        f"  {'param':<6} {'value':>12}   {'stderr':>10}  unit",
    ]
    for name in result.free:
        err = result.stderr[name]
        err_txt = f"± {err:.3g}" if err is not None else "not identifiable"
        lines.append(
            f"  {name:<6} {result.params[name]:>12.6g}   {err_txt:>10}  {EVENT_PARAM_UNITS[name]}"
        )
    th = result.threshold

    def f(x):
        return "n/a" if x is None else f"{x:.4g}"

    lines.append(
        f"  threshold F1_i: mean {f(th['F1_mean'])} ± {f(th['F1_mean_stderr'])}, "
        f"sd {f(th['F1_sd'])} ± {f(th['F1_sd_stderr'])} (M g)"
    )
    if result.level is not None:
        lv = result.level
        lines.append(
            f"  level F0_i:     mean {f(lv['F0_mean'])} ± {f(lv['F0_mean_stderr'])}, "
            f"sd {f(lv['F0_sd'])} ± {f(lv['F0_sd_stderr'])} (M g)"
        )
    lines.append(
        f"  converged {result.converged} ({result.message}), {result.iterations} iterations"
    )
    for c in result.curves:
        lines.append(
            f"    {c['file']:<28} {c['n_events']:>4} events  rms {f(c['rms'])} Mg "
            f"(noise {c['noise_sigma']:.3g})"
        )
    return "\n".join(lines)
