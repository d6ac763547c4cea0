"""``granfric sweep``: cycle observables over k values × log-spaced drive speeds (CSV/.npz)."""

from __future__ import annotations

import io
import time

import numpy as np

from granfric._results import OBSERVABLES as _FLOAT_OBSERVABLES

from ._common import (
    SWEEP_FORMATS,
    add_g,
    add_grid_V,
    add_model_flags,
    add_run_flags,
    check_out,
    check_positive,
    check_speeds,
    fail,
    finite_float,
    params_from_args,
)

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


def k_list(text: str) -> list[float]:
    """argparse type: comma-separated spring constants."""
    return [finite_float(part) for part in text.split(",") if part.strip()] or [finite_float(text)]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="cycle observables over k values x log-spaced drive speeds (CSV or .npz)",
        description="Evaluate the stick-slip cycle for every (k, V): V log-spaced in "
        "[V-min, V-max]. One row per point; empty cells where the regime has no such "
        "value. Output format from the extension: .csv or .npz (one array per column).",
    )
    p.add_argument("--k", type=k_list, required=True, help="spring constants, N/m (a,b,...)")
    p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
    add_g(p)
    add_grid_V(p)
    add_model_flags(p, apparatus=False)
    p.add_argument("--out", required=True, help="output file (.csv or .npz)")
    add_run_flags(p)
    from ._distributed import add_flags

    add_flags(p)
    p.set_defaults(run=run)


def _format_column(values: np.ndarray) -> list[bytes]:
    """Shortest round-trip text of each float (``orjson``'s Ryu, e.g. ``0.00001``, ``1e+16``);
    NaN (no such value) → empty cell.

    Python's ``repr`` (or numpy's ``astype(str)``) costs 0.4-1 µs a value, which made
    writing a 200,000-row table take longer than computing it; orjson formats a whole
    column in C at about 0.1 µs a value."""
    import orjson

    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.size == 0:
        return []
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")
    for i in np.flatnonzero(~np.isfinite(values)).tolist():  # orjson writes them as null
        text[i] = b""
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
    """The table as CSV: header, then one line per point, columns in SWEEP_COLUMNS order."""
    columns = []
    for name in SWEEP_COLUMNS:
        values = table[name]
        if values.dtype.kind in "US":
            encoded = {}  # a few distinct names (regimes, statuses): encode each once
            texts = values.tolist()
            columns.append([encoded.get(v) or encoded.setdefault(v, v.encode()) for v in texts])
        else:
            columns.append(_format_column(values))
    lines = [",".join(SWEEP_COLUMNS).encode("utf-8")]
    lines.extend(map(b",".join, zip(*columns, strict=True)))
    return b"\n".join(lines) + b"\n"


def _npz_bytes(table) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **table)
    return buf.getvalue()


def run(args) -> int:
    from granfric._io import OutputExistsError, atomic_write_bytes

    params = params_from_args(args)
    for i, k in enumerate(args.k):
        if not k > 0:
            fail(args.command, f"--k value {i + 1} = {k!r} N/m must be > 0")
    check_positive(args, M=args.M)
    check_speeds(args)
    import jax

    writer = jax.process_index() == 0  # with several processes, process 0 writes the table
    out = check_out(args, SWEEP_FORMATS, check_exists=writer)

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
    if not writer:
        return 0
    data = _npz_bytes(table) if out.suffix.lower() == ".npz" else _csv_bytes(table)
    try:
        atomic_write_bytes(out, data, force=args.force)
    except OutputExistsError as exc:
        fail(args.command, str(exc))
    elapsed = time.perf_counter() - start

    import granfric as gf

    counts = ", ".join(f"{name} {int(np.sum(table['regime'] == name))}" for name in gf.REGIMES)
    failed = int(np.sum(table["status_code"] != 0))
    print(
        f"granfric sweep: {table['k'].size} points ({len(args.k)} k x {args.n_V} V) in "
        f"{elapsed:.1f} s: {counts}, not ok {failed} -> {out}"
    )
    return 0
