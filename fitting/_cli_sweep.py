"""``granfric sweep``, ``granfric vc``, ``granfric phase-diagram``: the transition from the CLI.

- ``sweep``: cycle observables over k values × log-spaced drive speeds, to CSV or .npz.
- ``vc``: the critical drive speed V_c for one spring and plate.
- ``phase-diagram``: the regime map over (V, k) with V_c(k), to PNG or PDF.

``cli.SUBCOMMANDS`` maps each of the three names to this module, and ``build_parser`` calls
``add_parser`` once per name; ``add_parser`` therefore adds whichever of this module's
subcommands the parser does not have yet (the first call adds all three, later ones none).
"""

from __future__ import annotations

import io
import math
import time
from pathlib import Path

import numpy as np

from granfric._results import OBSERVABLES as _FLOAT_OBSERVABLES

from ._outpath import check_output_path
from .cli import UsageError, add_model_flags, finite_float, print_json

#: The CSV/npz columns, in order: inputs, regime, the observables, status, then extras.
SWEEP_COLUMNS = (
    "k",
    "M",
    "V",
    "regime",
    "period",
    "amplitude",
    "dx_max",
    "dx_min",
    "v_max",
    "slip_duration",
    "status",
    "stick_duration",
    "dx_steady",
)
SWEEP_FORMATS = (".csv", ".npz")
FIGURE_FORMATS = (".png", ".pdf")


def _k_list(text: str) -> list[float]:
    """argparse type: comma-separated spring constants."""
    return [finite_float(part) for part in text.split(",") if part.strip()] or [finite_float(text)]


def _add_g(parser) -> None:
    parser.add_argument("--g", type=finite_float, default=9.81, help="gravity, m/s^2")


def _add_grid_V(parser, *, n_default=None) -> None:
    group = parser.add_argument_group("drive speeds (log-spaced)")
    group.add_argument("--V-min", dest="V_min", type=finite_float, required=True, help="m/s")
    group.add_argument("--V-max", dest="V_max", type=finite_float, required=True, help="m/s")
    group.add_argument(
        "--n-V",
        dest="n_V",
        type=int,
        required=n_default is None,
        default=n_default,
        help="number of speeds (>= 2)",
    )


def _add_run_flags(parser) -> None:
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.add_argument("--chunk-size", type=int, default=16384, help="points per compiled call")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def add_parser(sub) -> None:
    if "sweep" not in sub.choices:
        p = sub.add_parser(
            "sweep",
            help="cycle observables over k values x log-spaced drive speeds (CSV or .npz)",
            description="Evaluate the stick-slip cycle for every (k, V): V log-spaced in "
            "[V-min, V-max]. One row per point; empty cells where the regime has no such "
            "value. Output format from the extension: .csv or .npz (one array per column).",
        )
        p.add_argument("--k", type=_k_list, required=True, help="spring constants, N/m (a,b,...)")
        p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
        _add_g(p)
        _add_grid_V(p)
        add_model_flags(p, apparatus=False)
        p.add_argument("--out", required=True, help="output file (.csv or .npz)")
        _add_run_flags(p)
        p.set_defaults(run=run_sweep)
    if "vc" not in sub.choices:
        p = sub.add_parser(
            "vc",
            help="critical drive speed V_c for one spring and plate",
            description="Print the critical drive speed V_c above which the plate slides "
            "steadily (the root of the slip's first velocity minimum).",
        )
        p.add_argument("--k", type=finite_float, required=True, help="spring constant, N/m")
        p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
        _add_g(p)
        add_model_flags(p, apparatus=False)
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.set_defaults(run=run_vc)
    if "phase-diagram" not in sub.choices:
        p = sub.add_parser(
            "phase-diagram",
            help="regime map over (V, k) with V_c(k) (PNG or PDF)",
            description="Draw the regime (stick-slip, oscillatory, steady sliding) over "
            "log-spaced k and V, with the critical speed V_c(k) drawn over it.",
        )
        group = p.add_argument_group("spring constants (log-spaced)")
        group.add_argument("--k-min", dest="k_min", type=finite_float, required=True, help="N/m")
        group.add_argument("--k-max", dest="k_max", type=finite_float, required=True, help="N/m")
        group.add_argument("--n-k", dest="n_k", type=int, default=40, help="number of k (>= 2)")
        _add_grid_V(p, n_default=160)
        p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
        _add_g(p)
        add_model_flags(p, apparatus=False)
        p.add_argument("--out", required=True, help="output figure (.png or .pdf)")
        _add_run_flags(p)
        p.set_defaults(run=run_phase_diagram)


def _fail(command: str, message: str):
    raise UsageError(f"granfric {command}: error: {message}")


def _params(args):
    import granfric as gf

    try:
        return gf.FrictionParams(alpha=args.alpha, b=args.b, F0=args.F0, F1=args.F1, n=args.n)
    except ValueError as exc:
        _fail(args.command, str(exc))


def _check_positive(args, **values) -> None:
    for flag, value in values.items():
        if not value > 0:
            _fail(args.command, f"--{flag} = {value!r} must be > 0")


def _check_speeds(args) -> None:
    _check_positive(args, **{"V-min": args.V_min, "V-max": args.V_max, "g": args.g})
    if args.V_min >= args.V_max:
        _fail(args.command, f"--V-min = {args.V_min!r} m/s must be < --V-max = {args.V_max!r} m/s")
    if args.n_V < 2:
        _fail(args.command, f"--n-V = {args.n_V} must be >= 2")
    if args.chunk_size < 1:
        _fail(args.command, f"--chunk-size = {args.chunk_size} must be >= 1")


def _check_out(args, allowed) -> Path:
    out = Path(args.out)
    if out.suffix.lower() not in allowed:
        _fail(
            args.command,
            f"--out {args.out!r}: unknown extension {out.suffix or '(none)'!r}; "
            f"expected one of {', '.join(allowed)}",
        )
    return check_output_path(out, force=args.force, prog=f"granfric {args.command}")


def _format_column(values: np.ndarray) -> np.ndarray:
    """Shortest round-trip text of each float; NaN (no such value) → empty cell."""
    text = np.asarray(values, dtype=float).astype(str)  # numpy's shortest round-trip repr
    text[~np.isfinite(values)] = ""
    return text


def sweep_table(params, k, M, V, g, *, chunk_size, progress) -> dict[str, np.ndarray]:
    """Columns of the sweep: every (k, V), k slowest (row-major over the grid)."""
    import granfric as gf

    k = np.asarray(k, dtype=float)
    V = np.asarray(V, dtype=float)
    cycle = gf.sweep(
        params,
        gf.Apparatus(k=k[:, None], M=M, V=V[None, :], g=g),
        chunk_size=chunk_size,
        progress=progress,
    )
    shape = (k.size, V.size)
    status = np.asarray(cycle.status).ravel()
    table = {
        "k": np.broadcast_to(k[:, None], shape).ravel(),
        "M": np.full(k.size * V.size, float(M)),
        "V": np.broadcast_to(V[None, :], shape).ravel(),
        "regime": np.asarray(cycle.regime, dtype=str).ravel(),
        "status": np.asarray(gf.STATUSES)[np.clip(status, 0, len(gf.STATUSES) - 1)],
    }
    for name in _FLOAT_OBSERVABLES:
        table[name] = np.asarray(getattr(cycle, name), dtype=float).ravel()
    table["regime_code"] = np.asarray(cycle.regime_code).ravel()
    table["status_code"] = status
    return {name: table[name] for name in (*SWEEP_COLUMNS, "regime_code", "status_code")}


def _csv_bytes(table) -> bytes:
    columns = []
    for name in SWEEP_COLUMNS:
        values = table[name]
        columns.append(values if values.dtype.kind in "US" else _format_column(values))
    lines = [",".join(SWEEP_COLUMNS)]
    lines.extend(",".join(row) for row in zip(*columns, strict=True))
    return ("\n".join(lines) + "\n").encode("utf-8")


def _npz_bytes(table) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **table)
    return buf.getvalue()


def run_sweep(args) -> int:
    from ._io import OutputExistsError, atomic_write_bytes

    params = _params(args)
    for i, k in enumerate(args.k):
        if not k > 0:
            _fail(args.command, f"--k value {i + 1} = {k!r} N/m must be > 0")
    _check_positive(args, M=args.M)
    _check_speeds(args)
    out = _check_out(args, SWEEP_FORMATS)

    start = time.perf_counter()
    V = np.geomspace(args.V_min, args.V_max, args.n_V)
    table = sweep_table(
        params,
        args.k,
        args.M,
        V,
        args.g,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
    )
    data = _npz_bytes(table) if out.suffix.lower() == ".npz" else _csv_bytes(table)
    try:
        atomic_write_bytes(out, data, force=args.force)
    except OutputExistsError as exc:
        _fail(args.command, str(exc))
    elapsed = time.perf_counter() - start

    import granfric as gf

    counts = ", ".join(f"{name} {int(np.sum(table['regime'] == name))}" for name in gf.REGIMES)
    failed = int(np.sum(table["status_code"] != 0))
    print(
        f"granfric sweep: {table['k'].size} points ({len(args.k)} k x {args.n_V} V) in "
        f"{elapsed:.1f} s: {counts}, not ok {failed} -> {out}"
    )
    return 0


def run_vc(args) -> int:
    import granfric as gf

    params = _params(args)
    _check_positive(args, k=args.k, M=args.M, g=args.g)
    Vc = float(gf.critical_velocity(params, args.k, args.M, args.g))
    inputs = {
        "k": args.k,
        "M": args.M,
        "g": args.g,
        "alpha": args.alpha,
        "b": args.b,
        "F0": args.F0,
        "F1": args.F1,
        "n": args.n,
    }
    found = math.isfinite(Vc)
    if args.json:
        print_json({"Vc": Vc if found else None, **inputs})
    elif found:
        print(
            f"V_c = {Vc * 1e3:.6g} mm/s ({Vc:.10g} m/s) for k = {args.k:g} N/m, "
            f"M = {args.M * 1e3:g} g; alpha = {args.alpha:g} 1/s, b = {args.b:g} kg/s, "
            f"F0 = {args.F0:g} Mg, F1 = {args.F1:g} Mg, n = {args.n:g}"
        )
    if not found:
        print(
            "granfric vc: no critical speed found (no bracket between the slowest and "
            "fastest drives tried)"
        )
        return 1
    return 0


def run_phase_diagram(args) -> int:
    import granfric as gf

    params = _params(args)
    _check_positive(args, **{"k-min": args.k_min, "k-max": args.k_max, "M": args.M})
    if args.k_min >= args.k_max:
        _fail(args.command, f"--k-min = {args.k_min!r} N/m must be < --k-max = {args.k_max!r} N/m")
    if args.n_k < 2:
        _fail(args.command, f"--n-k = {args.n_k} must be >= 2")
    _check_speeds(args)
    out = _check_out(args, FIGURE_FORMATS)

    start = time.perf_counter()
    fig = gf.plot_phase_diagram(
        params,
        args.M,
        np.geomspace(args.k_min, args.k_max, args.n_k),
        np.geomspace(args.V_min, args.V_max, args.n_V),
        g=args.g,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
    )
    try:
        gf.save_figure(
            fig, out.with_suffix(""), formats=(out.suffix.lower()[1:],), force=args.force
        )
    except FileExistsError as exc:
        _fail(args.command, str(exc))
    print(
        f"granfric phase-diagram: {args.n_k} k x {args.n_V} V in "
        f"{time.perf_counter() - start:.1f} s -> {out}"
    )
    return 0
