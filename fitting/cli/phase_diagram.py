"""``granfric phase-diagram``: the regime map over (V, k) with V_c(k), to PNG or PDF."""

from __future__ import annotations

import time

import numpy as np

from ._common import (
    FIGURE_FORMATS,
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


def add_parser(sub) -> None:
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
    add_grid_V(p, n_default=160)
    p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
    add_g(p)
    add_model_flags(p, apparatus=False)
    p.add_argument("--out", required=True, help="output figure (.png or .pdf)")
    add_run_flags(p)
    p.set_defaults(run=run)


def run(args) -> int:
    import granfric as gf

    params = params_from_args(args)
    check_positive(args, **{"k-min": args.k_min, "k-max": args.k_max, "M": args.M})
    if args.k_min >= args.k_max:
        fail(args.command, f"--k-min = {args.k_min!r} N/m must be < --k-max = {args.k_max!r} N/m")
    if args.n_k < 2:
        fail(args.command, f"--n-k = {args.n_k} must be >= 2")
    check_speeds(args)
    out = check_out(args, FIGURE_FORMATS)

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
        fail(args.command, str(exc))
    print(
        f"granfric phase-diagram: {args.n_k} k x {args.n_V} V in "
        f"{time.perf_counter() - start:.1f} s -> {out}"
    )
    return 0
