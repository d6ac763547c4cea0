"""``granfric fit DATASET --events``: the event-conditioned fit of recorded slips."""

from __future__ import annotations

from pathlib import Path

from ._common import UsageError, check_output_path, print_json


def run_cli(args, prog: str = "granfric fit") -> int:
    """``granfric fit DATASET --events``: catalogue, fit, print and write the report."""
    from .._data import DatasetError, load_dataset
    from .._event_fit import (
        DEFAULT_EVENT_FREE,
        EVENT_PARAM_NAMES,
        EventProblem,
        dataset_recordings,
        fit_events,
        table,
        write_event_report,
    )

    names = [t.strip() for t in args.free.split(",") if t.strip()]
    if args.free == "alpha,b,F0,F1":  # the plain fit's default: F1 is per event here
        names = list(DEFAULT_EVENT_FREE)
    bad = [n for n in names if n not in EVENT_PARAM_NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise UsageError(
            f"{prog}: error: --free {args.free!r} with --events: expected distinct names from "
            f"{','.join(EVENT_PARAM_NAMES)} (F1 is per event; its spread is reported)"
        )
    init = {}
    for item in (t.strip() for t in args.init.split(",") if t.strip()):
        name, _, value = item.partition("=")
        try:
            init[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"{prog}: error: --init {item!r}: expected name=number") from None
    if args.max_events is not None and args.max_events < 1:
        raise UsageError(f"{prog}: error: --max-events {args.max_events}: expected >= 1")
    if args.posterior:
        from .._event_fit import shared_free
        from .._event_posterior import hyper_names
        from ._fit_posterior import check_cli_args

        hyper = (*hyper_names(args.random_F0), "noise_scale")
        try:
            check_cli_args(args, shared_free(names, args.random_F0), hyper)
        except ValueError as exc:
            raise UsageError(f"{prog}: error: {exc}") from None
    out = Path(args.out) if args.out else None
    if out is not None:
        check_output_path(out, force=args.force, prog=prog, folder=True, empty=True)
    try:
        dataset = load_dataset(args.dataset)
        recs, evs, _ = dataset_recordings(
            dataset,
            progress=not args.quiet,
            curves=args.curve or None,
            max_events=args.max_events,
            seed=args.seed,
        )
        problem = EventProblem(recs, evs, names, init, g=dataset.g, random_F0=args.random_F0)
    except (DatasetError, ValueError) as exc:
        raise UsageError(f"{prog}: error: {str(exc).splitlines()[0]}") from None
    loss = args.loss or "huber"
    args.loss = loss
    result = fit_events(
        recs,
        evs,
        names,
        init,
        loss="huber" if loss == "student-t" else loss,
        max_steps=args.max_steps,
        progress=not args.quiet,
        problem=problem,
    )
    if out is not None:
        write_event_report(out, problem, result, args.dataset, force=args.force)
    posterior = None
    if args.posterior:
        from .._posterior import summary_table, write_posterior
        from ._fit_posterior import run_events_cli

        posterior = run_events_cli(args, recs, evs, problem, result, prog)
        if out is not None:
            write_posterior(out, posterior, force=True)
    if args.json:
        obj = result.as_json()
        if posterior is not None:
            obj["posterior"] = posterior.summary
        print_json(obj)
    else:
        print(table(result))
        if posterior is not None:
            print(summary_table(posterior))
        if out is not None:
            print(f"  report written to {out}")
    return 0
