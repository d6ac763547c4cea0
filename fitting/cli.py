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
import json
import math
import sys

#: Subcommand name -> module defining ``add_parser(subparsers)`` and ``run(args) -> int``.
#: Modules are imported lazily so that ``granfric --help`` stays fast.
SUBCOMMANDS = {
    "simulate": "fitting._cli_simulate",
    "data": "fitting._cli_data",
    "fit": "fitting._cli_fit",
    "sweep": "fitting._cli_sweep",
    "vc": "fitting._cli_sweep",
    "phase-diagram": "fitting._cli_sweep",
    "figures": "fitting._cli_figures",
    "reproduce": "fitting._cli_reproduce",
    "events": "fitting._cli_events",
}


class UsageError(Exception):
    """A bad flag or value: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints the usage block)
        raise UsageError(f"{self.prog}: error: {message}")


def finite_float(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def add_model_flags(parser: argparse.ArgumentParser, *, apparatus: bool = True) -> None:
    """Flags for the friction parameters (defaults: the paper's) and the apparatus."""
    from granfric._params import paper_params_dict

    paper = paper_params_dict()
    if apparatus:
        group = parser.add_argument_group("apparatus (SI)")
        group.add_argument("--k", type=finite_float, required=True, help="spring constant, N/m")
        group.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
        group.add_argument("--V", type=finite_float, required=True, help="drive speed, m/s")
        group.add_argument("--g", type=finite_float, default=9.81, help="gravity, m/s^2")
    group = parser.add_argument_group("friction parameters (default: the paper's values)")
    group.add_argument("--alpha", type=finite_float, default=paper["alpha"], help="1/s")
    group.add_argument("--b", type=finite_float, default=paper["b"], help="kg/s")
    group.add_argument("--F0", type=finite_float, default=paper["F0"], help="units of M g")
    group.add_argument("--F1", type=finite_float, default=paper["F1"], help="units of M g")
    group.add_argument("--n", type=finite_float, default=paper["n"], help="Avrami exponent")


def model_from_args(args):
    """Build (FrictionParams, Apparatus) from parsed flags; ValueError becomes UsageError."""
    import granfric as gf

    try:
        params = gf.FrictionParams(alpha=args.alpha, b=args.b, F0=args.F0, F1=args.F1, n=args.n)
        apparatus = gf.Apparatus(k=args.k, M=args.M, V=args.V, g=args.g)
    except ValueError as exc:
        raise UsageError(f"granfric {args.command}: error: {exc}") from None
    return params, apparatus


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="granfric",
        description=__doc__.split("\n\n")[0] + " SI units throughout.",
    )
    from granfric import __version__

    parser.add_argument("--version", action="version", version=f"granfric {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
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
    """Expose every CPU core as a JAX device (sweeps shard their batches over devices).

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


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in ("sweep", "phase-diagram"):
        use_all_cpu_cores()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.run(args) or 0)
    except UsageError as exc:
        print(str(exc).splitlines()[0], file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granfric: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    # Run the imported module's main, so subcommands and this block share one UsageError.
    from fitting.cli import main as _main

    sys.exit(_main())
