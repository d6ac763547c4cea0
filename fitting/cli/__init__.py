"""granfric: stick-slip friction of sheared granular layers (the Furukawa-Hayakawa model).

Subcommands (SI units throughout):

    granfric reproduce        fit the bundled curves, draw every figure, write a report
    granfric simulate         simulate one apparatus and print the cycle observables
    granfric sweep            observables over spring constants x drive speeds
    granfric vc               critical drive speed of one spring and plate
    granfric phase-diagram    regime map over (V, k)
    granfric figures          the paper's figures from simulation
    granfric fit              fit friction parameters to a dataset
    granfric data import-wpd  add a WebPlotDigitizer export to a dataset
    granfric events           catalogue the slip events of recorded force series

Errors in flags or values print one line and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ._common import Parser, UsageError

__all__ = ["main", "build_parser", "SUBCOMMANDS", "UsageError"]

#: Subcommand name -> module defining ``add_parser(subparsers)`` and ``run(args) -> int``.
#: Modules are imported lazily so that ``granfric --help`` stays fast.
SUBCOMMANDS = {
    "simulate": "fitting.cli.simulate",
    "data": "fitting.cli.data",
    "fit": "fitting.cli.fit",
    "sweep": "fitting.cli.sweep",
    "vc": "fitting.cli.vc",
    "phase-diagram": "fitting.cli.phase_diagram",
    "figures": "fitting.cli.figures",
    "reproduce": "fitting.cli.reproduce",
    "events": "fitting.cli.events",
}


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="granfric",
        description=__doc__.split("\n\n")[0] + " SI units throughout.",
    )
    from granfric import __version__

    parser.add_argument("--version", action="version", version=f"granfric {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in SUBCOMMANDS.values():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        mod.add_parser(sub)
    return parser


def use_all_cpu_cores() -> None:
    """Expose every CPU core as a JAX device (sweeps shard their batches over devices,
    posterior sampling its chains).

    Must run before JAX initialises its backend; an explicit device count in XLA_FLAGS wins.
    """
    import os

    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        if cores and cores > 1:
            os.environ["XLA_FLAGS"] = (
                f"{flags} --xla_force_host_platform_device_count={cores}".strip()
            )


def use_loop_kernels() -> None:
    """Let XLA:CPU compile the solvers' loops into single kernels
    (``granfric.configure_xla_cpu``) for the ``granfric`` program's runs that are
    running-bound: posterior sampling (``fit --posterior``: a leapfrog step took 0.33 of the
    time and the whole process 0.48, ``python benchmarks/bench_posterior.py --xla-flag``)
    and event fits (``fit --events``: the 410 slips of data/colas2019 in 0.51 of the time,
    ``python benchmarks/bench_event_fit.py --xla-flag``). A least-squares fit of curves,
    mostly compiling, took as long either way (``bench_fit.py --quick``), and a sweep, whose
    loops run 4096 lanes at once, gained less (0.84–0.97 of its steady-state time,
    ``bench_sweep.py --xla-flag``): both are left with XLA's defaults.

    Only where JAX has not started its backend (the setting is read then, and applies to
    the whole process); ``GRANFRIC_XLA_DEFAULTS=1`` and ``XLA_FLAGS`` holding XLA's extra
    options of the user's own leave it off (``configure_xla_cpu``).
    """
    from granfric._compile import _backend_started, configure_xla_cpu

    if not _backend_started():
        configure_xla_cpu()


#: Commands that compile nothing, so they need neither JAX nor the compilation cache.
_NO_COMPILATION = frozenset({"events"})


def main(argv=None) -> int:
    """The ``granfric`` program: ``argv`` defaults to ``sys.argv[1:]``. Called so (as the
    program is), a posterior run or an event fit also sets XLA's loop kernels for its
    process (``use_loop_kernels``); called with ``argv`` from Python, it leaves the XLA
    settings of the caller's process as they are, besides the CPU devices below."""
    program = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        fit = bool(argv) and argv[0] == "fit"
        posterior = fit and "--posterior" in argv
        if argv and (argv[0] in ("sweep", "phase-diagram") or posterior):
            use_all_cpu_cores()  # sweeps shard points, posterior sampling shards chains
        if program and (posterior or (fit and "--events" in argv)):
            use_loop_kernels()
        if argv and argv[0] == "sweep":  # before granfric is imported (see _distributed)
            from ._distributed import initialize_from_argv

            initialize_from_argv(argv[0], argv[1:])
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command not in _NO_COMPILATION:
            import granfric

            granfric.enable_compilation_cache()  # GRANFRIC_CACHE_DIR; GRANFRIC_NO_CACHE=1: off
        from granfric._compile import tracing_gc

        with tracing_gc():  # fewer collector passes while tracing (granfric._compile)
            return int(args.run(args) or 0)
    except UsageError as exc:
        print(str(exc).splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granfric: interrupted", file=sys.stderr)
        return 130
