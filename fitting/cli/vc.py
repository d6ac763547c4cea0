"""``granfric vc``: the critical drive speed V_c for one spring and plate."""

from __future__ import annotations

import math

from ._common import (
    add_g,
    add_model_flags,
    check_positive,
    finite_float,
    params_from_args,
    print_json,
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "vc",
        help="critical drive speed V_c for one spring and plate",
        description="Print the critical drive speed V_c above which the plate slides "
        "steadily (the root of the slip's first velocity minimum).",
    )
    p.add_argument("--k", type=finite_float, required=True, help="spring constant, N/m")
    p.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
    add_g(p)
    add_model_flags(p, apparatus=False)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def run(args) -> int:
    import granfric as gf

    params = params_from_args(args)
    check_positive(args, k=args.k, M=args.M, g=args.g)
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
