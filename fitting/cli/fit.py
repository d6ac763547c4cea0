"""``granfric fit``: fit friction parameters to a dataset (docs/fitting.md)."""

from __future__ import annotations

import math

from ._common import UsageError, check_output_path, print_json

_PROG = "granfric fit"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit friction parameters to a dataset",
        description="Fit the Furukawa-Hayakawa friction parameters (alpha, b, F0, F1; "
        "optionally n) to the curves of DATASET_DIR (docs/fitting.md).",
    )
    p.add_argument("dataset", metavar="DATASET_DIR")
    p.add_argument(
        "--free",
        default="alpha,b,F0,F1",
        help="comma-separated parameters to fit (from alpha,b,F0,F1,n)",
    )
    p.add_argument("--init", default="", help="start values, e.g. alpha=120,b=0.3 (SI / Mg)")
    p.add_argument("--method", choices=("exact", "smooth"), default="exact")
    p.add_argument("--optimizer", choices=("lm", "optimistix-lm", "adam-lbfgs"), default="lm")
    p.add_argument(
        "--loss",
        choices=("l2", "huber", "student-t"),
        default=None,
        help="misfit / likelihood: default l2 (huber with --events); student-t: --posterior "
        "only, its fit uses huber",
    )
    p.add_argument(
        "--events",
        action="store_true",
        help="event-conditioned fit of force/deflection recordings: alpha, b, F0 shared, each "
        "catalogued slip from its own threshold (fitting.fit_events)",
    )
    p.add_argument(
        "--random-F0",
        action="store_true",
        dest="random_F0",
        help="with --events: each slip slides against its own dynamic level F0_i (fitted, or "
        "sampled as F0_i ~ Normal(F0, F0_sd) with --posterior) instead of one shared F0",
    )
    p.add_argument(
        "--max-events",
        type=int,
        default=None,
        metavar="N",
        help="with --events: at most N events per recording, a draw seeded by --seed",
    )
    p.add_argument(
        "--curve",
        action="append",
        default=None,
        metavar="FILE",
        help="with --events: fit only this recording (repeatable)",
    )
    p.add_argument("--starts", type=int, default=1, help="number of starts (best kept)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the multi-start perturbations and of the posterior chains",
    )
    p.add_argument("--max-steps", type=int, default=200, help="iterations per optimiser run")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--out",
        default=None,
        metavar="RESULT_DIR",
        help="write report.json, provenance.json and a plot per curve",
    )
    p.add_argument("--force", action="store_true", help="overwrite a non-empty RESULT_DIR")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    post = p.add_argument_group("posterior sampling (NUTS, after the fit; docs/fitting.md)")
    post.add_argument("--posterior", action="store_true", help="sample the posterior")
    post.add_argument("--chains", type=int, default=4, help="chains (vmapped), default 4")
    post.add_argument("--samples", type=int, default=500, help="draws per chain, default 500")
    post.add_argument("--warmup", type=int, default=500, help="adaptation steps, default 500")
    post.add_argument(
        "--max-doublings",
        type=int,
        default=8,
        help="NUTS tree-depth limit: at most 2**N - 1 leapfrog steps per draw, default 8",
    )
    post.add_argument(
        "--prior",
        action="append",
        metavar="NAME=DIST(A,B)",
        help="override a prior, e.g. alpha=lognormal(150,3); kinds: lognormal(median,factor), "
        "loguniform(lo,hi), uniform(lo,hi), normal(mean,sd); repeatable",
    )
    p.set_defaults(run=run)


def _parse_free(text):
    from .._problem import PARAM_NAMES

    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in PARAM_NAMES]
    if bad or not names:
        raise UsageError(
            f"{_PROG}: error: --free {text!r}: expected names from {','.join(PARAM_NAMES)}"
        )
    if len(set(names)) != len(names):
        raise UsageError(f"{_PROG}: error: --free {text!r} names a parameter twice")
    return tuple(names)


def _parse_init(text):
    from .._problem import PARAM_NAMES

    init = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in PARAM_NAMES:
            raise UsageError(
                f"{_PROG}: error: --init item {item!r}: expected name=value with name in "
                f"{','.join(PARAM_NAMES)}"
            )
        try:
            number = float(value)
        except ValueError:
            raise UsageError(f"{_PROG}: error: --init {name}: not a number: {value!r}") from None
        if not math.isfinite(number) or number <= 0 and name != "F0":
            raise UsageError(f"{_PROG}: error: --init {name} = {value} must be finite and > 0")
        init[name] = number
    return init


def run(args) -> int:
    from pathlib import Path

    if args.events:
        if args.loss == "student-t" and not args.posterior:
            raise UsageError(f"{_PROG}: error: --loss student-t needs --posterior")
        from ._fit_events import run_cli

        return run_cli(args, _PROG)
    for flag, value in (
        ("--max-events", args.max_events),
        ("--curve", args.curve),
        ("--random-F0", args.random_F0 or None),
    ):
        if value is not None:
            raise UsageError(f"{_PROG}: error: {flag} needs --events")
    args.loss = args.loss or "l2"
    free = _parse_free(args.free)
    init = _parse_init(args.init)
    if args.starts < 1:
        raise UsageError(f"{_PROG}: error: --starts must be >= 1, got {args.starts}")
    if args.max_steps < 1:
        raise UsageError(f"{_PROG}: error: --max-steps must be >= 1, got {args.max_steps}")
    if args.posterior:
        from ._fit_posterior import check_cli_args

        try:
            check_cli_args(args, free)
        except ValueError as exc:
            raise UsageError(f"{_PROG}: error: {exc}") from None
    elif args.loss == "student-t":
        raise UsageError(f"{_PROG}: error: --loss student-t needs --posterior")
    out = Path(args.out) if args.out else None
    if out is not None:
        check_output_path(out, force=args.force, prog=_PROG, folder=True, empty=True)

    from .._data import DatasetError, load_dataset

    try:
        dataset = load_dataset(args.dataset)
    except DatasetError as exc:
        raise UsageError(f"{_PROG}: error: {exc}") from None

    from .._optimise import fit
    from .._problem import FitProblem

    try:
        problem = FitProblem(dataset, free, init, method=args.method)
    except ValueError as exc:
        raise UsageError(f"{_PROG}: error: {exc}") from None
    result = fit(
        dataset,
        free,
        init,
        method=args.method,
        optimizer=args.optimizer,
        loss="huber" if args.loss == "student-t" else args.loss,
        starts=args.starts,
        seed=args.seed,
        max_steps=args.max_steps,
        progress=not args.quiet,
        problem=problem,
    )
    if out is not None:
        from .._report import write_report

        try:
            write_report(out, problem, result, args.dataset, force=args.force)
        except FileExistsError as exc:
            raise UsageError(f"{_PROG}: error: {exc}") from None
    posterior = None
    if args.posterior:
        from .._posterior import summary_table, write_posterior
        from ._fit_posterior import run_cli

        posterior = run_cli(args, dataset, problem, result, _PROG)
        if out is not None:
            write_posterior(out, posterior, force=True)
    if args.json:
        obj = result.as_json()
        if posterior is not None:
            obj["posterior"] = posterior.summary
        print_json(obj)
    else:
        from .._report import table

        print(table(result))
        if posterior is not None:
            print(summary_table(posterior))
        if out is not None:
            print(f"  report written to {out}")
    return 0
