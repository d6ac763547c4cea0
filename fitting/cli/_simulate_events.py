"""``granfric simulate --n-events N``: random-threshold slips and a recording of them.

Kept apart from the simulate command's module so that the command only adds its flags
and calls :func:`run_events`; everything about events lives here.
"""

from __future__ import annotations

import io
import math
import tempfile
from pathlib import Path

import numpy as np

from ._common import UsageError, finite_float

_PROG = "granfric simulate"


def add_event_flags(p) -> None:
    group = p.add_argument_group(
        "random thresholds (with --n-events: slip i starts at (F0 + F1_i) M g, "
        "F1_i ~ Normal(F1, F1_sd) truncated > 0; --out then writes the force recording "
        "t, F/(M g) as a force_series dataset)"
    )
    group.add_argument("--n-events", type=int, default=None, help="number of slip events")
    group.add_argument("--F1-sd", type=finite_float, default=0.0, help="sd of F1_i, units of M g")
    group.add_argument("--seed", type=int, default=0, help="seed of the threshold draws")
    group.add_argument("--fs", type=finite_float, default=2000.0, help="recording rate, Hz")
    group.add_argument(
        "--noise", type=finite_float, default=0.0, help="Gaussian noise sd of the recording, M g"
    )


def run_events(args, params, apparatus) -> dict:
    """Simulate the events, write ``--out`` if asked; return the JSON ``events`` object."""
    import jax

    import granfric as gf

    if args.n_events < 1:
        raise UsageError(f"{_PROG}: error: --n-events = {args.n_events} must be >= 1")
    if args.F1_sd < 0:
        raise UsageError(f"{_PROG}: error: --F1-sd = {args.F1_sd} Mg must be >= 0")
    if args.fs <= 0:
        raise UsageError(f"{_PROG}: error: --fs = {args.fs} Hz must be > 0")
    if args.noise < 0:
        raise UsageError(f"{_PROG}: error: --noise = {args.noise} Mg must be >= 0")
    out = Path(args.out) if args.out else None
    if out is not None:
        if out.suffix != ".csv":
            raise UsageError(f"{_PROG}: error: --out {out}: the recording is a .csv file")
    key = jax.random.key(args.seed)
    events = gf.random_threshold_slips(
        params, apparatus, key, F1_sd=args.F1_sd, n_events=args.n_events
    )
    summary = events.summary()
    bad = args.n_events - summary["n"]
    if bad:
        names = sorted(set(events.status_name) - {"ok"})
        print(f"{_PROG}: warning: {bad} events did not re-stick ({', '.join(names)})", flush=True)
    if out is not None:
        if summary["n"] == 0:
            raise UsageError(f"{_PROG}: error: no event re-stuck: no recording to write")
        t, F = gf.sample_recording(
            params, apparatus, events, args.fs, noise=args.noise, key=jax.random.fold_in(key, 1)
        )
        _write_recording(out, t, F, args, force=args.force)
        summary["out"] = str(out)
        summary["samples"] = int(t.size)
    return summary


def _write_recording(out: Path, t, F, args, *, force: bool) -> None:
    """The recording as a force_series CSV with its dataset.toml entry beside it.

    A missing manifest is created (title and reference naming the simulation); an existing
    one gets the entry appended by ``fitting.import_wpd`` (which checks the entry and
    writes both files atomically, the CSV first).
    """
    from granfric._io import atomic_write_text

    from .._data import import_wpd

    buf = io.StringIO()
    buf.write("t_s,F_over_Mg\n")
    np.savetxt(buf, np.column_stack([t, F]), delimiter=",", fmt="%.10e")
    manifest = out.parent / "dataset.toml"
    note = (
        f"granfric simulate: alpha={args.alpha:g} 1/s, b={args.b:g} kg/s, F0={args.F0:g}, "
        f"F1={args.F1:g} (sd {args.F1_sd:g}) Mg, n={args.n:g}, {args.n_events} events, "
        f"seed {args.seed}, fs {args.fs:g} Hz, noise {args.noise:g} Mg"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    if not manifest.exists():
        atomic_write_text(
            manifest,
            'title = "Random-threshold stick-slip recordings (granfric simulate)"\n'
            'reference = "Synthetic: granfric simulate --n-events (Furukawa-Hayakawa slips, '
            'one random threshold per event)"\n'
            f"g = {args.g!r}\n",
        )
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / out.name
        src.write_text(buf.getvalue())
        try:
            import_wpd(
                src,
                out.parent,
                "force_series",
                "s",
                "1",
                args.k,
                args.M,
                V=args.V,
                note=note,
                force=force,
                file_name=out.name,
            )
        except (ValueError, FileExistsError) as exc:
            raise UsageError(f"{_PROG}: error: {str(exc).splitlines()[0]}") from None


def print_events(summary: dict) -> None:
    def fmt(key, scale, unit):
        value = summary.get(key)
        return "n/a" if value is None or not math.isfinite(value) else f"{value * scale:.4g} {unit}"

    print(f"  events          {summary['n']} re-stuck")
    print(f"  drop            {fmt('drop_mean', 1, 'Mg')} (sd {fmt('drop_sd', 1, 'Mg')})")
    print(f"  recurrence      {fmt('recurrence_mean', 1, 's')} (sd {fmt('recurrence_sd', 1, 's')})")
    print(f"  slip duration   {fmt('slip_duration_mean', 1e3, 'ms')} (mean)")
    print(f"  peak velocity   {fmt('v_peak_mean', 1e3, 'mm/s')} (mean)")
    if "out" in summary:
        print(f"  recording       {summary['out']} ({summary['samples']} samples, t, F/(M g))")
