"""From a slip-event catalogue to the classic curves the fit reads (docs/events.md).

The paper took its curves from Nasuno et al.'s figures: one slip-velocity profile, one
friction-velocity loop, the period and amplitude against V. A recording of irregular
stick-slip gives the same products as ensemble averages over its events:

* ``slip_velocity``: the slider velocity v(tau) averaged over the events, tau the time
  since each event's onset (sample-aligned), from 0 to the median slip duration;
* ``friction_velocity``: per event, v and the friction F_d / (M g) = F - a / g (a = dv/dt,
  from the equation of motion M a = k dx - F_d) at ``LOOP_POINTS`` equally spaced fractions
  of its slip (onset to re-stick), averaged over the events at each fraction;
* ``period_vs_V`` and ``amplitude_vs_V``: the mean recurrence (onset to next onset) and the
  mean peak-to-trough deflection (F_peak - F_min) M g / k of each recording, one point per
  recording, one curve per (k, M).

sigma of the first two is the root mean square over the curve of the event-to-event sd at
each point (the dataset format holds one sigma per curve): the spread of single events, not
the error of the mean. The per-recording sd of period and amplitude are written in each
entry's provenance; those curves state no sigma (the fit's default then applies).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ._catalogue import EventCatalogue

#: Points of the friction-velocity loop, onset to re-stick.
LOOP_POINTS = 60
#: Fewest events of quality "ok" a recording needs to give ensemble curves.
MIN_EVENTS = 3


def _ok(cat: EventCatalogue) -> np.ndarray:
    return np.flatnonzero(cat.events["quality"] == "ok")


def slip_velocity_ensemble(cat: EventCatalogue):
    """Mean slip-velocity profile aligned at onset: (tau s, v mean m/s, v sd m/s, n events)."""
    sel = _ok(cat)
    on = cat.index[sel, 0]
    n_tau = int(round(float(np.median(cat.events["slip_duration"][sel])) / _dt(cat))) + 1
    n_tau = min(max(n_tau, 3), cat.t.size - int(on.max()))
    rows = cat.v[on[:, None] + np.arange(n_tau)[None, :]]
    return np.arange(n_tau) * _dt(cat), rows.mean(0), rows.std(0, ddof=1), sel.size


def friction_velocity_ensemble(cat: EventCatalogue):
    """Mean loop over the slip fraction: (v mean m/s, F_d/(M g) mean, F_d sd, n events)."""
    sel = _ok(cat)
    accel = np.gradient(cat.v, cat.t)
    friction = cat.F_smooth - accel / cat.g
    phase = np.linspace(0.0, 1.0, LOOP_POINTS)
    vs, fs = [], []
    for i in sel:
        on, _, _, rs = cat.index[i]
        tt = cat.t[on : rs + 1]
        if tt.size < 3:
            continue
        target = tt[0] + phase * (tt[-1] - tt[0])
        vs.append(np.interp(target, tt, cat.v[on : rs + 1]))
        fs.append(np.interp(target, tt, friction[on : rs + 1]))
    vs, fs = np.array(vs), np.array(fs)
    return vs.mean(0), fs.mean(0), fs.std(0, ddof=1), len(vs)


def _dt(cat):
    return float(np.median(np.diff(cat.t)))


def cycle_point(cat: EventCatalogue):
    """(period s, period sd, amplitude m, amplitude sd) from the "ok" events."""
    sel = _ok(cat)
    rec = cat.events["recurrence"][sel]
    rec = rec[np.isfinite(rec)]
    amp = (cat.events["F_peak"][sel] - cat.events["F_min"][sel]) * cat.M * cat.g / cat.k
    return float(rec.mean()), float(rec.std(ddof=1)), float(amp.mean()), float(amp.std(ddof=1))


def _csv(x, y, header):
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([x, y]), delimiter=",", header=header, comments="", fmt="%.10g")
    return buf.getvalue()


def _toml(value):
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _toml_item(value):
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return _toml(str(value) if value is None else value)


def _stem(file):
    name = Path(file or "recording").name
    for suffix in (".gz", ".csv"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return name


def ensemble_entries(catalogues: Sequence[EventCatalogue]):
    """The ensemble curves as (file, entry dict, x, y, provenance dict), in file units.

    Recordings with fewer than ``MIN_EVENTS`` "ok" events are left out, and so are period
    and amplitude curves of fewer than 3 drive speeds (the format's minimum); the second
    value returned lists them as (file, reason).
    """
    out, skipped = [], []
    points = {}  # (k, M) -> list of (V, period, sd, amplitude, sd, file, n)
    for cat in catalogues:
        n_ok = _ok(cat).size
        if n_ok < MIN_EVENTS:
            skipped.append((cat.file, f"{n_ok} events of quality 'ok' (< {MIN_EVENTS})"))
            continue
        stem = _stem(cat.file)
        base = dict(k=cat.k, M=cat.M, V=cat.V)
        tau, v, v_sd, n = slip_velocity_ensemble(cat)
        sigma = float(np.sqrt(np.mean(v_sd**2)))
        out.append(
            (
                f"slip_velocity_{stem}.csv",
                dict(kind="slip_velocity", x_unit="ms", y_unit="mm/s", **base, sigma=sigma * 1e3),
                tau * 1e3,
                v * 1e3,
                dict(source=cat.file, n_events=n, sigma_is="rms event-to-event sd"),
                f"mean slip velocity of {n} events of {cat.file}, aligned at onset; sigma: "
                "event-to-event sd (rms over the curve)",
            )
        )
        vm, fm, f_sd, n = friction_velocity_ensemble(cat)
        sigma = float(np.sqrt(np.mean(f_sd**2)))
        out.append(
            (
                f"friction_velocity_{stem}.csv",
                dict(kind="friction_velocity", x_unit="mm/s", y_unit="1", **base, sigma=sigma),
                vm * 1e3,
                fm,
                dict(source=cat.file, n_events=n, sigma_is="rms event-to-event sd"),
                f"mean friction-velocity loop of {n} events of {cat.file} over the slip "
                "fraction, onset to re-stick; sigma: event-to-event sd of F_d (rms)",
            )
        )
        period, p_sd, amp, a_sd = cycle_point(cat)
        point = (cat.V, period, p_sd, amp, a_sd, cat.file, n_ok)
        points.setdefault((cat.k, cat.M), []).append(point)
    for (k, M), pts in points.items():
        pts = sorted(pts)
        groups = [[]]
        for p in pts:  # x must increase strictly: a repeated V starts another curve
            if groups[-1] and groups[-1][-1][0] == p[0]:
                groups.append([])
            groups[-1].append(p)
        for g_i, group in enumerate(groups):
            if len(group) < 3:  # the dataset format's minimum for a curve
                skipped.append(
                    (
                        ", ".join(str(p[5]) for p in group),
                        f"period_vs_V/amplitude_vs_V at k = {k:g} N/m: {len(group)} "
                        "recording(s) with events, a curve needs 3 drive speeds",
                    )
                )
                continue
            suffix = f"_k{k:g}" + (f"_{g_i + 1}" if len(groups) > 1 else "")
            V = np.array([p[0] for p in group])
            for kind, col, unit, scale in (
                ("period_vs_V", 1, "s", 1.0),
                ("amplitude_vs_V", 3, "um", 1e6),
            ):
                y = np.array([p[col] for p in group]) * scale
                sd = [p[col + 1] * scale for p in group]
                prov = dict(
                    sources=[p[5] for p in group],
                    n_events=[p[6] for p in group],
                    sd=sd,
                    sd_unit=unit,
                )
                out.append(
                    (
                        f"{kind}{suffix}.csv",
                        dict(kind=kind, x_unit="um/s", y_unit=unit, k=k, M=M),
                        V * 1e6,
                        y,
                        prov,
                        f"mean over the events of each recording; event-to-event sd per "
                        f"point in provenance.sd ({unit})",
                    )
                )
    return out, skipped


def write_ensemble_dataset(
    catalogues: Sequence[EventCatalogue],
    directory: str | Path,
    *,
    source: str | None = None,
    source_hash: str | None = None,
    force: bool = False,
) -> tuple[Path, list]:
    """Write the ensemble curves of ``catalogues`` as a dataset (docs/dataset-format.md).

    Args:
        catalogues: one :class:`EventCatalogue` per recording.
        directory: the dataset directory to write (created if missing).
        source, source_hash: the source dataset's path and ``dataset_hash``, recorded in
            the manifest's provenance.
        force: overwrite existing files.

    Returns:
        (directory, skipped): skipped lists (file, reason) for recordings left out.

    Raises:
        ValueError: no recording has enough events for any curve.
        FileExistsError: a file to write exists and ``force`` is false (checked before
            anything is written).
    """
    from .._io import atomic_write_text

    directory = Path(directory)
    entries, skipped = ensemble_entries(catalogues)
    if not entries:
        reasons = "; ".join(f"{f}: {r}" for f, r in skipped)
        raise ValueError(f"no recording has enough events for ensemble curves ({reasons})")
    files = [directory / e[0] for e in entries] + [directory / "dataset.toml"]
    if not force:
        for path in files:
            if path.exists():
                raise FileExistsError(f"{path} exists; pass --force to overwrite it")
    lines = [
        "# Ensemble curves of a slip-event catalogue (granfric events --to-dataset).",
        'title = "Ensemble curves of catalogued slip events"',
        f"reference = {_toml('slip-event catalogue of ' + (source or 'recordings'))}",
        f"g = {_toml(float(catalogues[0].g))}",
        "",
        "[provenance]",
        'generator = "granfric events --to-dataset"',
    ]
    if source:
        lines.append(f"source = {_toml(str(source))}")
    if source_hash:
        lines.append(f"source_hash = {_toml(source_hash)}")
    for file, entry, x, y, prov, note in entries:
        atomic_write_text(directory / file, _csv(x, y, "x,y"), force=True)
        lines += ["", "[[curves]]", f"file = {_toml(file)}"]
        for key in ("kind", "x_unit", "y_unit", "k", "M", "V", "sigma"):
            if entry.get(key) is not None:
                lines.append(f"{key} = {_toml(entry[key])}")
        lines.append(f"note = {_toml(note)}")
        lines.append("[curves.provenance]")
        for key, value in prov.items():
            if value is None:
                continue
            if isinstance(value, list):
                items = ", ".join(_toml_item(v) for v in value)
                lines.append(f"{key} = [{items}]")
            else:
                lines.append(f"{key} = {_toml(value)}")
    atomic_write_text(directory / "dataset.toml", "\n".join(lines) + "\n", force=True)
    return directory, skipped
