"""``granfric fit DATASET --posterior``: flags checked before any work, sampling, warnings."""

from __future__ import annotations

import sys
import warnings

from .._posterior import (
    MAX_DOUBLINGS_LIMIT,
    PosteriorWarning,
    Prior,
    parse_prior,
    sample_posterior,
)
from ._common import UsageError


def _cli_priors(items, free, extra=("noise_scale",)) -> dict[str, Prior]:
    priors = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--prior {item!r}: expected name=dist(a, b)")
        if name not in (*free, *extra):
            raise ValueError(
                f"--prior {item!r}: {name!r} is not sampled; expected one of "
                f"{', '.join((*free, *extra))}"
            )
        try:
            priors[name] = parse_prior(text)
        except ValueError as exc:
            raise ValueError(f"--prior {name}: {exc}") from None
    return priors


def check_cli_args(args, free, extra=("noise_scale",)) -> None:
    """Check the ``--posterior`` flags before any work (ValueError with a one-line reason)."""
    for flag, value, low in (("chains", args.chains, 1), ("samples", args.samples, 4)):
        if value < low:
            raise ValueError(f"--{flag} must be >= {low}, got {value}")
    if args.warmup < 0:
        raise ValueError(f"--warmup must be >= 0, got {args.warmup}")
    if not 1 <= args.max_doublings <= MAX_DOUBLINGS_LIMIT:
        raise ValueError(
            f"--max-doublings must be from 1 to {MAX_DOUBLINGS_LIMIT}, got {args.max_doublings}"
        )
    _cli_priors(args.prior, free, extra)


def run_cli(args, dataset, problem, fit_result, prog):
    """The ``granfric fit --posterior`` part of the command: sample, warn, return the
    result (``fitting.cli.fit`` prints and writes it)."""
    priors = _cli_priors(args.prior, problem.free)
    if "noise_scale" in priors and args.loss == "l2":
        if all(c.sigma is not None for c in problem.curves):
            raise UsageError(
                f"{prog}: error: --prior noise_scale: every curve states its sigma and the "
                "loss is l2, so the noise scale is fixed at 1"
            )
    return _sample(sample_posterior, args, prog, priors, fit_result, problem, dataset)


def _sample(sampler, args, prog, priors, fit_result, problem, *data):
    """Run ``sampler(*data, ...)`` with the command's settings; its failed diagnostics
    (``PosteriorWarning``) go to stderr as ``prog: warning: ...`` lines."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PosteriorWarning)
        result = sampler(
            *data,
            loss=args.loss,
            priors=priors,
            chains=args.chains,
            samples=args.samples,
            warmup=args.warmup,
            seed=args.seed,
            max_doublings=args.max_doublings,
            fit_result=fit_result,
            problem=problem,
            progress=not args.quiet,
        )
    for w in caught:
        if issubclass(w.category, PosteriorWarning):
            sys.stderr.write(f"{prog}: warning: {w.message}\n")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result


def run_events_cli(args, recordings, events, problem, fit_result, prog):
    """The ``granfric fit --events --posterior`` part: the posterior of the random-threshold
    model given the recorded slips (``fitting.sample_event_posterior``)."""
    from .._event_posterior import hyper_names, sample_event_posterior

    hyper = (*hyper_names(problem.random_F0), "noise_scale")
    priors = _cli_priors(args.prior, problem.free, hyper)
    return _sample(
        sample_event_posterior, args, prog, priors, fit_result, problem, recordings, events
    )
