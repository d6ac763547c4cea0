"""Slip-event catalogue of a recorded spring force (docs/events.md).

A recording is the spring force F = k dx / (M g) (units of the slider weight M g) sampled
in time. Stick-slip makes it a sawtooth: during a stick the slider rests and the force
rises on a straight ramp at k V / (M g); at a slip it falls, and at re-stick the next ramp
begins. The catalogue finds every slip and measures it. Numpy only, no JAX.

Steps (each a function below):

1. Checks: finite samples, strictly increasing time, no gaps, plausible force values.
2. Despike: samples farther than ``SPIKE_SIGMAS`` noise sd from a 5-point running median
   are replaced by that median (isolated impulsive spikes; a 5-point median keeps a
   monotone slip edge intact).
3. Denoise: a centred moving average of ``smooth`` samples, F_s; the slider velocity is
   v = V - (M g / k) dF_s/dt.
4. Detect: a hysteresis (zig-zag) pass over F_s records alternating maxima and minima
   whose swings exceed ``min_drop``; each maximum followed by a minimum is a slip.
5. Measure: a straight line is fitted to the stick ramp just before the peak and another
   to the ramp just after the trough. Because the slider never moves backward, the force
   deficit below the ramp, D = ramp - F_s = (k/Mg) (slider displacement since the ramp
   left off), only grows through the slip; the onset is the last sample before the trough
   whose deficit is at most ``ONSET_SIGMAS`` sd of F_s, and the re-stick is the first
   sample after the trough within that distance of the following ramp.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

#: Fields of one catalogued event, in order (SI; forces in units of M g).
EVENT_FIELDS = (
    "t_onset",
    "t_peak",
    "t_restick",
    "F_onset",
    "F_peak",
    "F_restick",
    "drop",
    "stick_duration",
    "slip_duration",
    "recurrence",
    "v_peak",
    "quality",
)
#: Numeric fields summarised per recording (mean, sd, CV).
SUMMARY_FIELDS = (
    "drop",
    "stick_duration",
    "slip_duration",
    "recurrence",
    "F_onset",
    "F_peak",
    "F_restick",
    "v_peak",
)
#: A sample this many noise sd off the 5-point running median is a spike.
SPIKE_SIGMAS = 6.0
#: Default detection threshold: a slip must drop the denoised force by this many noise sd.
DROP_SIGMAS = 6.0
#: Onset and re-stick: the force is on a ramp while within this many sd (of F_s) of it.
ONSET_SIGMAS = 3.0
#: The slider counts as still while v is below this many velocity-noise sd (or V / 10).
STILL_SIGMAS = 5.0
#: Fraction of a stick next to a slip that its ramp line is fitted to: local, so that a
#: ramp curved by creep is followed to the onset.
RAMP_FRACTION = 0.15
#: A ramp slope outside this range of k V / (M g) gets the quality flag "ramp_slope".
SLOPE_RANGE = (0.5, 1.5)
#: |F/(M g)| above this is not a friction force (a friction coefficient of 100).
ABSURD_FORCE = 100.0
#: Noise sd floor, as a fraction of the force range (noise-free synthetic series).
NOISE_FLOOR = 1e-4
#: Fewest samples a recording may have.
MIN_SAMPLES = 50


class RecordingError(ValueError):
    """A recording that cannot be catalogued: the message names what is wrong and where."""


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class EventCatalogue:
    """The slip events of one recording (``catalogue_events``; docs/events.md).

    Attributes:
        file: name of the recording (the dataset file), or None.
        k, M, V, g: spring constant (N/m), slider mass (kg), drive speed (m/s), gravity
            (m/s^2).
        events: complete events, a read-only mapping field -> array (``EVENT_FIELDS``;
            times in s, forces in units of M g, ``v_peak`` in m/s, ``quality`` strings:
            "ok" or flags joined by "+": "short_stick" (no ramp before the slip: the onset
            is taken at the peak), "no_restick_ramp" (no ramp after it: the re-stick is
            taken at the trough), "ramp_slope" (a neighbouring ramp's slope is outside
            ``SLOPE_RANGE`` times k V / (M g): not a stick, or strong creep)).
            NaN where a field is undefined (``stick_duration`` of the first event,
            ``recurrence`` of the last).
        n_cut_start, n_cut_end: events cut by the start or the end of the recording; they
            are left out of ``events`` and of the summary.
        summary: counts, mean/sd/CV per field, correlations (see ``summarise``).
        reason: why the catalogue is empty, or None.
        noise_sd: noise sd of the despiked force (units of M g).
        min_drop: the detection threshold used (units of M g).
        n_spikes: samples replaced by the despiking.
        smooth: moving-average width in samples.
        t, F, F_smooth, v: the time (s), despiked force, denoised force (units of M g) and
            slider velocity (m/s) series, for plots and ensemble averages.
        index: sample indices of each event's onset, peak, trough and re-stick, shape (n, 4).
    """

    file: str | None
    k: float
    M: float
    V: float
    g: float
    events: Mapping[str, np.ndarray]
    n_cut_start: int
    n_cut_end: int
    summary: Mapping[str, Any]
    reason: str | None
    noise_sd: float
    min_drop: float
    n_spikes: int
    smooth: int
    t: np.ndarray
    F: np.ndarray
    F_smooth: np.ndarray
    v: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return int(self.events["t_onset"].size)

    def event(self, i: int) -> dict:
        """Event ``i`` as a dict of plain Python values (NaN becomes None)."""
        return {name: _plain(self.events[name][i]) for name in EVENT_FIELDS}

    def as_json(self) -> dict:
        """``{"file", "k", "M", "V", "n_events", "events", "summary"}``, JSON-ready."""
        return {
            "file": self.file,
            "k": self.k,
            "M": self.M,
            "V": self.V,
            "n_events": len(self),
            "events": [self.event(i) for i in range(len(self))],
            "summary": {key: _plain(value) for key, value in self.summary.items()},
        }

    def to_csv(self) -> str:
        """The events as CSV text: a header line of ``EVENT_FIELDS``, one row per event."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(EVENT_FIELDS)
        for i in range(len(self)):
            row = []
            for name in EVENT_FIELDS:
                value = self.events[name][i]
                row.append(value if name == "quality" else f"{float(value):.10g}")
            writer.writerow(row)
        return buf.getvalue()


def _plain(value):
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --------------------------------------------------------------------------- checks
def check_recording(t, F) -> tuple[np.ndarray, np.ndarray]:
    """Float64 copies of a recording, or :class:`RecordingError` naming what is wrong.

    Rejected: arrays of different lengths or not 1-D, fewer than ``MIN_SAMPLES`` samples,
    NaN or infinite samples (gaps), repeated or decreasing times, a sampling gap (an
    interval over twice the median), |F/(M g)| > ``ABSURD_FORCE``.
    """
    t = np.array(t, dtype=np.float64)
    F = np.array(F, dtype=np.float64)
    if t.ndim != 1 or F.ndim != 1 or t.shape != F.shape:
        raise RecordingError(
            f"time and force must be 1-D arrays of one length, got shapes {t.shape} and {F.shape}"
        )
    if t.size < MIN_SAMPLES:
        raise RecordingError(f"recording has {t.size} samples; at least {MIN_SAMPLES} needed")
    bad_t = ~np.isfinite(t)
    if bad_t.any():
        i = int(np.argmax(bad_t))
        raise RecordingError(f"time is {t[i]} at sample {i} ({int(bad_t.sum())} such samples)")
    bad = ~np.isfinite(F)
    if bad.any():
        i = int(np.argmax(bad))
        raise RecordingError(
            f"force is {F[i]} at t = {t[i]:.6g} s (sample {i}; {int(bad.sum())} non-finite "
            "samples): a gap in the recording; cut it out or catalogue the parts apart"
        )
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        what = "repeated" if dt[i] == 0 else "decreasing"
        raise RecordingError(
            f"{what} time stamp at sample {i + 1}: t = {t[i + 1]:.9g} s after {t[i]:.9g} s; "
            "times must increase strictly"
        )
    step = float(np.median(dt))
    if dt.max() > 2.0 * step:
        i = int(np.argmax(dt))
        raise RecordingError(
            f"sampling gap of {dt[i]:.6g} s after t = {t[i]:.9g} s (sampling interval "
            f"{step:.6g} s); catalogue the parts on either side apart"
        )
    big = np.abs(F) > ABSURD_FORCE
    if big.any():
        i = int(np.argmax(big))
        raise RecordingError(
            f"force F/(M g) = {F[i]:.6g} at t = {t[i]:.6g} s is absurd for friction (expected "
            f"|F/(M g)| <= {ABSURD_FORCE:g}); check the units of the recording"
        )
    return t, F


def _check_apparatus(k, M, V, g):
    for name, value, unit in (("k", k, "N/m"), ("M", M, "kg"), ("V", V, "m/s"), ("g", g, "m/s^2")):
        if value is None:
            raise RecordingError(f"{name} ({unit}) is needed to catalogue a recording")
        number = isinstance(value, int | float | np.floating | np.integer)
        if not (number and math.isfinite(value) and value > 0):
            raise RecordingError(f"{name} must be a finite number > 0 ({unit}), got {value!r}")
    return float(k), float(M), float(V), float(g)


# --------------------------------------------------------------------------- signal
def running_median5(x: np.ndarray) -> np.ndarray:
    """5-point centred running median (the two samples at each end use edge padding)."""
    padded = np.pad(x, 2, mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, 5)
    return np.sort(windows, axis=1)[:, 2]


def noise_sd(F: np.ndarray) -> float:
    """Robust noise sd of a series: 1.4826 MAD of the first differences / sqrt(2).

    The ramps and slips shift the differences little (a stick is most of a recording and
    its differences share one mean, which the median removes). For a quantised signal
    whose differences are mostly zero the MAD is zero; then the sd of the differences
    between their 5th and 95th percentiles is used.
    """
    d = np.diff(F)
    centre = np.median(d)
    mad = float(np.median(np.abs(d - centre)))
    if mad > 0:
        return 1.4826 * mad / math.sqrt(2.0)
    lo, hi = np.percentile(d, [5, 95])
    core = d[(d >= lo) & (d <= hi)]
    return float(np.std(core)) / math.sqrt(2.0)


def despike(F: np.ndarray, sd: float) -> tuple[np.ndarray, np.ndarray]:
    """Replace isolated spikes by the running median; returns (despiked, spike mask)."""
    med = running_median5(F)
    spikes = np.abs(F - med) > SPIKE_SIGMAS * sd
    return np.where(spikes, med, F), spikes


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of ``width`` (odd) samples; the ends average what exists."""
    half = width // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo = np.maximum(i - half, 0)
    hi = np.minimum(i + half + 1, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def zigzag(x: np.ndarray, h: float) -> tuple[list[int], list[int], int]:
    """Alternating extrema of ``x`` whose swings exceed ``h`` (hysteresis).

    Returns (indices, types, pending): types +1 for a maximum and -1 for a minimum; the
    last extremum is ``pending`` (+1/-1, 0 if none): the recording ended before the swing
    after it reached ``h``.
    """
    d = np.diff(x)
    turn = np.flatnonzero((d[:-1] != 0) & (np.sign(d[1:]) != np.sign(d[:-1]))) + 1
    cand = np.concatenate([[0], turn, [x.size - 1]])
    vals = x[cand].tolist()
    cand = cand.tolist()
    idx, typ = [], []
    trend = 0
    hi = lo = vals[0]
    hi_i = lo_i = cand[0]
    for j, v in zip(cand, vals, strict=True):
        if trend > 0:
            if v > hi:
                hi, hi_i = v, j
            elif v < hi - h:
                idx.append(hi_i), typ.append(1)
                trend, lo, lo_i = -1, v, j
        elif trend < 0:
            if v < lo:
                lo, lo_i = v, j
            elif v > lo + h:
                idx.append(lo_i), typ.append(-1)
                trend, hi, hi_i = 1, v, j
        else:
            if v > hi:
                hi, hi_i = v, j
            if v < lo:
                lo, lo_i = v, j
            if v < hi - h:
                idx.append(hi_i), typ.append(1)
                trend, lo, lo_i = -1, v, j
            elif v > lo + h:
                idx.append(lo_i), typ.append(-1)
                trend, hi, hi_i = 1, v, j
    pending = 0
    if trend < 0:
        idx.append(lo_i), typ.append(-1)
        pending = -1
    elif trend > 0:
        idx.append(hi_i), typ.append(1)
        pending = 1
    return idx, typ, pending


def _line(t, y, lo, hi):
    """Least-squares line through samples lo..hi-1: (slope, value at t=0 of the centre, tc)."""
    tt = t[lo:hi]
    tc = float(tt.mean())
    x = tt - tc
    yy = y[lo:hi]
    sxx = float(x @ x)
    slope = float(x @ (yy - yy.mean())) / sxx if sxx > 0 else 0.0
    return slope, float(yy.mean()), tc


# --------------------------------------------------------------------------- catalogue
def catalogue_events(
    recording,
    y=None,
    *,
    kind: str | None = None,
    k: float | None = None,
    M: float | None = None,
    V: float | None = None,
    g: float = 9.81,
    file: str | None = None,
    smooth: int = 7,
    min_drop: float | None = None,
) -> EventCatalogue:
    """Find and measure the slip events of one recording (module docstring; docs/events.md).

    Args:
        recording: a ``force_series`` or ``deflection_series`` :class:`fitting.Curve`
            (k, M, V and the file name are taken from it), or the sample times (s).
        y: with times: the force F/(M g) (``kind="force_series"``, the default) or the
            deflection dx in m (``kind="deflection_series"``).
        kind: with times: which of the two ``y`` is.
        k, M, V: spring constant (N/m), slider mass (kg), drive speed (m/s); from the curve
            when one is given (values given here then win).
        g: gravitational acceleration, m/s^2 (a dataset's ``g``).
        file: name recorded with the catalogue.
        smooth: width of the denoising moving average, samples (odd, >= 3).
        min_drop: smallest force drop counted as a slip, units of M g; default
            ``DROP_SIGMAS`` times the noise sd.

    Returns:
        An :class:`EventCatalogue`. A recording without slips gives an empty catalogue with
        its ``reason``; a recording that cannot be read as one (NaN, time not increasing,
        a gap, absurd values) raises :class:`RecordingError`.
    """
    if y is None:
        curve = recording
        if getattr(curve, "kind", None) not in ("force_series", "deflection_series"):
            raise RecordingError(
                f"a slip catalogue needs a force_series or deflection_series curve, got "
                f"{getattr(curve, 'kind', type(curve).__name__)!r}"
            )
        t_in, y_in, kind = curve.x, curve.y, curve.kind
        k = curve.k if k is None else k
        M = curve.M if M is None else M
        V = curve.V if V is None else V
        file = curve.file if file is None else file
    else:
        t_in, y_in = recording, y
        kind = "force_series" if kind is None else kind
        if kind not in ("force_series", "deflection_series"):
            raise RecordingError(
                f"kind must be 'force_series' or 'deflection_series', got {kind!r}"
            )
    k, M, V, g = _check_apparatus(k, M, V, g)
    if not (isinstance(smooth, int | np.integer) and smooth >= 3 and smooth % 2 == 1):
        raise RecordingError(f"smooth must be an odd number of samples >= 3, got {smooth!r}")
    Mg = M * g
    y_arr = np.asarray(y_in, dtype=np.float64)
    F_raw = y_arr * (k / Mg) if kind == "deflection_series" else y_arr
    t, F_raw = check_recording(t_in, F_raw)

    # floor: a noise-free series has differences equal to rounding error
    floor = NOISE_FLOOR * float(np.ptp(F_raw))
    sd_raw = max(noise_sd(F_raw), floor)
    F, spikes = despike(F_raw, sd_raw) if sd_raw > 0 else (F_raw.copy(), np.zeros(t.size, bool))
    sd = max(noise_sd(F), floor)
    F_s = moving_average(F, int(smooth))
    # velocity from the twice-smoothed force (a triangular kernel of 2 smooth - 1 samples):
    # a derivative amplifies noise
    v = V - (Mg / k) * np.gradient(moving_average(F_s, int(smooth)), t)
    sd_s = sd / math.sqrt(smooth)
    if min_drop is None:
        h = DROP_SIGMAS * sd
    else:
        if not (math.isfinite(min_drop) and min_drop > 0):
            raise RecordingError(f"min_drop must be > 0 (units of M g), got {min_drop!r}")
        h = float(min_drop)

    base = dict(
        file=file, k=k, M=M, V=V, g=g, noise_sd=sd, min_drop=h,
        n_spikes=int(spikes.sum()), smooth=int(smooth), t=t, F=F, F_smooth=F_s, v=v,
    )  # fmt: skip
    span = float(np.ptp(F_s))
    if sd == 0.0 or span == 0.0:
        return _empty(base, f"flat signal: the force is constant ({F[0]:.6g} M g); no slips")
    if h <= 0:
        return _empty(base, "noise sd is zero: pass min_drop")

    idx, typ, pending = zigzag(F_s, h)
    # velocity noise: the force noise through the smoothing and the derivative (white noise;
    # the recordings' noise is correlated and gives ~1.6 times this on their sticks)
    box = np.ones(int(smooth)) / smooth
    kernel = np.convolve(box, box)
    dkernel = (np.r_[kernel, 0.0, 0.0] - np.r_[0.0, 0.0, kernel]) / (2.0 * np.median(np.diff(t)))
    sd_v = (Mg / k) * sd * float(np.sqrt(np.sum(dkernel**2)))
    rows = _measure(
        t, F_s, v, idx, typ, pending,
        delta=ONSET_SIGMAS * sd_s,
        v_still=max(STILL_SIGMAS * sd_v, 0.1 * V),
        smooth=int(smooth),
        rate=k * V / Mg,
    )  # fmt: skip
    complete = [r for r in rows if r["cut"] is None]
    n_start = sum(r["cut"] == "start" for r in rows)
    n_end = sum(r["cut"] == "end" for r in rows)
    reason = None
    if not complete:
        reason = (
            f"no complete slip events: no drop of the denoised force exceeds min_drop = {h:.3g} M g"
            if not rows
            else f"no complete slip events ({n_start} cut by the start, {n_end} by the end)"
        )
    events = _columns(complete)
    index = np.array([r["index"] for r in complete], dtype=int).reshape(-1, 4)
    summary = summarise(events, n_cut_start=n_start, n_cut_end=n_end, reason=reason,
                        noise_sd=sd, min_drop=h, n_spikes=int(spikes.sum()))  # fmt: skip
    return EventCatalogue(
        events=events, n_cut_start=n_start, n_cut_end=n_end, summary=summary,
        reason=reason, index=index, **base,
    )  # fmt: skip


def _empty(base, reason):
    events = _columns([])
    summary = summarise(events, n_cut_start=0, n_cut_end=0, reason=reason,
                        noise_sd=base["noise_sd"], min_drop=base["min_drop"],
                        n_spikes=base["n_spikes"])  # fmt: skip
    return EventCatalogue(
        events=events, n_cut_start=0, n_cut_end=0, summary=summary, reason=reason,
        index=np.zeros((0, 4), int), **base,
    )  # fmt: skip


def _ramp_length(stick: int, smooth: int) -> int:
    """Samples of ramp fitted beside a slip: ``RAMP_FRACTION`` of the stick, at least
    ``10 smooth`` (a line through fewer is noisy), at most 45 % of it (the other end of the
    stick may be another slip's rounding)."""
    return int(min(max(RAMP_FRACTION * stick, 10 * smooth), 0.45 * stick))


def _measure(t, F_s, v, idx, typ, pending, *, delta, v_still, smooth, rate):
    """One row per maximum -> minimum pair of the zig-zag (see the module docstring)."""
    n = t.size
    guard = 2 * smooth
    min_ramp = max(3 * smooth, 10)
    rows = []
    prev_restick = None  # sample index of the previous event's re-stick
    prev_min = None
    for j in range(len(idx) - 1):
        if typ[j] != 1:
            prev_min = idx[j]
            continue
        p, q = idx[j], idx[j + 1]
        q_pending = pending == -1 and j + 1 == len(idx) - 1
        p_next = idx[j + 2] if j + 2 < len(idx) else n - 1
        left = prev_restick if prev_restick is not None else prev_min
        left = 0 if left is None else left
        flags = []

        # ramp before the peak -> onset
        hi_b = p - guard
        lo_b = max(left + guard, hi_b - _ramp_length(p - left, smooth))
        cut = None
        if hi_b - lo_b >= min_ramp:
            slope, mean, tc = _line(t, F_s, lo_b, hi_b)
            seg = slice(hi_b, q + 1)
            deficit = mean + slope * (t[seg] - tc) - F_s[seg]
            on = np.flatnonzero(deficit <= delta)
            i_on = hi_b + int(on[-1]) if on.size else hi_b
            # where the velocity is resolved (fast drives), it may show the start earlier
            i_vpk = hi_b + int(np.argmax(v[hi_b : q + 1]))
            still = np.flatnonzero(v[hi_b : i_vpk + 1] <= v_still)
            if still.size:
                i_on = min(i_on, hi_b + int(still[-1]))
            if not SLOPE_RANGE[0] <= slope / rate <= SLOPE_RANGE[1]:
                flags.append("ramp_slope")
        else:
            if prev_min is None and prev_restick is None:
                cut = "start"
            flags.append("short_stick")
            i_on = p
        # peak: the force maximum from the onset to the trough
        i_pk = i_on + int(np.argmax(F_s[i_on : q + 1]))

        # ramp after the trough -> re-stick
        lo_a = q + guard
        hi_a = min(lo_a + _ramp_length(p_next - q, smooth), p_next - guard, n)
        if hi_a - lo_a >= min_ramp:
            slope, mean, tc = _line(t, F_s, lo_a, hi_a)
            seg = slice(q, lo_a + 1)
            excess = F_s[seg] - (mean + slope * (t[seg] - tc))
            within = np.flatnonzero(excess <= delta)
            i_rs = q + int(within[0]) if within.size else lo_a
            # ... and the slider still moving after the force has met the ramp
            stopped = np.flatnonzero(v[q : hi_a + 1] <= v_still)
            if stopped.size:
                i_rs = max(i_rs, q + int(stopped[0]))
            if not SLOPE_RANGE[0] <= slope / rate <= SLOPE_RANGE[1]:
                if "ramp_slope" not in flags:
                    flags.append("ramp_slope")
        else:
            if q_pending:
                cut = "end" if cut is None else cut
            flags.append("no_restick_ramp")
            i_rs = q
        prev_restick = i_rs
        prev_min = q
        rows.append(
            dict(
                cut=cut,
                index=(i_on, i_pk, q, i_rs),
                t_onset=t[i_on],
                t_peak=t[i_pk],
                t_restick=t[i_rs],
                F_onset=F_s[i_on],
                F_peak=F_s[i_pk],
                F_restick=F_s[i_rs],
                F_min=F_s[q],
                v_peak=float(np.max(v[i_on : i_rs + 1])),
                quality="+".join(flags) if flags else "ok",
            )
        )
    # durations between neighbours (cut events still bound their neighbours' intervals)
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        b["stick_duration"] = b["t_onset"] - a["t_restick"] if a["cut"] != "end" else math.nan
        a["recurrence"] = b["t_onset"] - a["t_onset"]
    for r in rows:
        r.setdefault("stick_duration", math.nan)
        r.setdefault("recurrence", math.nan)
        r["drop"] = r["F_peak"] - r["F_restick"]
        r["slip_duration"] = r["t_restick"] - r["t_onset"]
    return rows


def _columns(rows) -> Mapping[str, np.ndarray]:
    out = {}
    for name in EVENT_FIELDS + ("F_min",):
        if name == "quality":
            arr = np.array([r[name] for r in rows], dtype=object)
        else:
            arr = np.array([float(r[name]) for r in rows], dtype=np.float64)
        arr.flags.writeable = False
        out[name] = arr
    return MappingProxyType(out)


def _corr(a, b):
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
        return math.nan
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def summarise(events, *, n_cut_start, n_cut_end, reason, noise_sd, min_drop, n_spikes) -> dict:
    """Counts, mean/sd/CV of each ``SUMMARY_FIELDS`` entry, and two correlations.

    Keys: ``n_events`` (complete), ``n_ok`` (quality "ok"), ``n_cut_start``,
    ``n_cut_end``, ``<field>_mean``, ``<field>_sd`` (sample sd, ddof = 1), ``<field>_cv``
    (sd / |mean|) over the complete events where the field is defined;
    ``drop_recurrence_correlation`` (Pearson r of each drop with the time to the next
    onset), ``stick_drop_correlation`` (of the stick before each slip with its drop);
    ``noise_sd``, ``min_drop`` (units of M g), ``n_spikes`` and ``reason`` (None unless
    the catalogue is empty). Undefined values are NaN (None in JSON).
    """
    n = int(events["t_onset"].size)
    out: dict[str, Any] = {
        "n_events": n,
        "n_ok": int(sum(q == "ok" for q in events["quality"])),
        "n_cut_start": int(n_cut_start),
        "n_cut_end": int(n_cut_end),
    }
    for name in SUMMARY_FIELDS:
        x = events[name]
        x = x[np.isfinite(x)]
        mean = float(x.mean()) if x.size else math.nan
        sd = float(x.std(ddof=1)) if x.size > 1 else math.nan
        out[f"{name}_mean"] = mean
        out[f"{name}_sd"] = sd
        out[f"{name}_cv"] = sd / abs(mean) if x.size > 1 and mean != 0 else math.nan
    out["drop_recurrence_correlation"] = _corr(events["drop"], events["recurrence"])
    out["stick_drop_correlation"] = _corr(events["stick_duration"], events["drop"])
    out["noise_sd"] = float(noise_sd)
    out["min_drop"] = float(min_drop)
    out["n_spikes"] = int(n_spikes)
    out["reason"] = reason
    return out
