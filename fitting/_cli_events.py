"""``granfric events``: the slip-event catalogue of each recording of a dataset (docs/events.md)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .cli import UsageError, finite_float, print_json

_PROG = "granfric events"
SERIES = ("force_series", "deflection_series")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "events",
        help="catalogue the slip events of recorded force or deflection series",
        description="Find and measure every slip event of the force_series and "
        "deflection_series curves of DATASET_DIR (docs/events.md): onset, peak and re-stick "
        "times and forces, drop, stick and slip durations, peak slider velocity, and a "
        "summary per recording. Forces in units of M g, SI otherwise.",
    )
    p.add_argument("dataset", metavar="DATASET_DIR")
    p.add_argument("--curve", default=None, metavar="FILE", help="only this recording")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="write per recording a catalogue CSV, a figure of a window of the recording "
        "and histograms of drop and recurrence",
    )
    p.add_argument(
        "--to-dataset",
        default=None,
        metavar="DIR",
        help="write the ensemble curves (slip velocity, friction-velocity loop, period and "
        "amplitude against V) as a dataset that granfric fit reads",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument(
        "--min-drop",
        type=finite_float,
        default=None,
        help="smallest force drop counted as a slip, units of M g (default: 6 noise sd)",
    )
    p.add_argument("--smooth", type=int, default=7, help="denoising width, samples (odd)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(run=run)


def _check_output_dir(path: Path, flag: str, force: bool, names=None) -> None:
    """Refuse a directory we may not write, or one holding files we would overwrite."""
    if path.exists():
        if not path.is_dir():
            raise UsageError(f"{_PROG}: error: {flag} {path} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{_PROG}: error: {flag} {path} is not writable")
        if not force and any(path.iterdir()):
            raise UsageError(
                f"{_PROG}: error: {flag} {path} exists and is not empty; pass --force to "
                "overwrite it"
            )
        return
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{_PROG}: error: {flag} {path}: cannot create it in {parent}")


def _stem(file: str) -> str:
    name = Path(file).name
    for suffix in (".gz", ".csv"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return name


def run(args) -> int:
    if args.smooth < 3 or args.smooth % 2 == 0:
        raise UsageError(f"{_PROG}: error: --smooth must be an odd number >= 3, got {args.smooth}")
    if args.min_drop is not None and args.min_drop <= 0:
        raise UsageError(f"{_PROG}: error: --min-drop must be > 0 (M g), got {args.min_drop}")
    out = Path(args.out) if args.out else None
    to_ds = Path(args.to_dataset) if args.to_dataset else None
    if out is not None:
        _check_output_dir(out, "--out", args.force)
    if to_ds is not None:
        _check_output_dir(to_ds, "--to-dataset", args.force)
    if out is not None and to_ds is not None and out.resolve() == to_ds.resolve():
        raise UsageError(f"{_PROG}: error: --out and --to-dataset must be different directories")

    from ._dataset import DatasetError, load_dataset
    from ._recordings._catalogue import RecordingError, catalogue_events

    try:
        dataset = load_dataset(args.dataset)
    except DatasetError as exc:
        raise UsageError(f"{_PROG}: error: {exc}") from None
    curves = [c for c in dataset.curves if c.kind in SERIES]
    if args.curve is not None:
        match = [c for c in dataset.curves if c.file == args.curve]
        if not match:
            files = ", ".join(c.file for c in curves) or "none"
            raise UsageError(
                f"{_PROG}: error: --curve {args.curve!r} is not in {args.dataset} "
                f"(recordings: {files})"
            )
        if match[0].kind not in SERIES:
            raise UsageError(
                f"{_PROG}: error: --curve {args.curve!r} is a {match[0].kind} curve; expected "
                "a force_series or deflection_series"
            )
        curves = match
    if not curves:
        raise UsageError(
            f"{_PROG}: error: {args.dataset} has no force_series or deflection_series curve"
        )

    catalogues = []
    for c in curves:
        try:
            cat = catalogue_events(c, g=dataset.g, smooth=args.smooth, min_drop=args.min_drop)
        except RecordingError as exc:
            raise UsageError(f"{_PROG}: error: {c.file}: {exc}") from None
        catalogues.append(cat)
        if not args.quiet:
            msg = f"{len(cat)} events" + (f" ({cat.reason})" if cat.reason else "")
            print(f"[{_PROG}] {c.file}: {msg}", file=sys.stderr)

    if out is not None:
        from ._io import atomic_write_bytes, atomic_write_text
        from ._recordings._plots import plot_histograms, plot_recording

        for cat in catalogues:
            stem = _stem(cat.file)
            atomic_write_text(out / f"{stem}_events.csv", cat.to_csv(), force=True)
            atomic_write_bytes(out / f"{stem}_recording.png", plot_recording(cat), force=True)
            atomic_write_bytes(out / f"{stem}_histograms.png", plot_histograms(cat), force=True)
    skipped = []
    if to_ds is not None:
        from ._dataset import dataset_hash
        from ._recordings._ensemble import write_ensemble_dataset

        try:
            _, skipped = write_ensemble_dataset(
                catalogues,
                to_ds,
                source=str(args.dataset),
                source_hash=dataset_hash(args.dataset),
                force=True,
            )
        except ValueError as exc:
            raise UsageError(f"{_PROG}: error: --to-dataset: {exc}") from None
        if not args.quiet:
            for file, reason in skipped:
                print(f"[{_PROG}] --to-dataset left out {file}: {reason}", file=sys.stderr)

    if args.json:
        print_json({"curves": [cat.as_json() for cat in catalogues]})
    else:
        print(_table(catalogues))
        if out is not None:
            print(f"  catalogues and figures written to {out}")
        if to_ds is not None:
            print(f"  ensemble dataset written to {to_ds}")
    return 0


def _fmt(x, spec):
    return "-" if x is None or x != x else format(x, spec)


def _table(catalogues) -> str:
    head = (
        f"{'file':<22} {'k N/m':>7} {'V um/s':>7} {'events':>6} {'ok':>4} {'cut':>4} "
        f"{'drop Mg':>8} {'CV':>5} {'recur s':>8} {'CV':>5} {'r(drop,rec)':>11}"
    )
    lines = [head]
    for cat in catalogues:
        s = cat.summary
        lines.append(
            f"{(cat.file or '-'):<22} {cat.k:>7.4g} {cat.V * 1e6:>7.4g} {len(cat):>6} "
            f"{s['n_ok']:>4} {s['n_cut_start'] + s['n_cut_end']:>4} "
            f"{_fmt(s['drop_mean'], '8.4f')} {_fmt(s['drop_cv'], '5.2f')} "
            f"{_fmt(s['recurrence_mean'], '8.4f')} {_fmt(s['recurrence_cv'], '5.2f')} "
            f"{_fmt(s['drop_recurrence_correlation'], '11.2f')}"
        )
        if cat.reason:
            lines.append(f"  {cat.reason}")
    return "\n".join(lines)
