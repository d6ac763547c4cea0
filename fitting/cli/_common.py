"""What the subcommands share: the one-line usage error, flag types, model flags, JSON output.

Every ``fitting.cli`` subcommand imports its shared helpers from here, never from the entry
point (``fitting.cli``), so the entry point stays at the top of the import graph.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

#: Output extensions of ``sweep`` and ``phase-diagram``.
SWEEP_FORMATS = (".csv", ".npz")
FIGURE_FORMATS = (".png", ".pdf")


class UsageError(Exception):
    """A bad flag or value: reported on one line, exit status 2."""


class Parser(argparse.ArgumentParser):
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


def add_g(parser) -> None:
    parser.add_argument("--g", type=finite_float, default=9.81, help="gravity, m/s^2")


def add_grid_V(parser, *, n_default=None) -> None:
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


def add_run_flags(parser) -> None:
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    parser.add_argument(
        "--chunk-size",
        type=int,
        default=4096,  # granfric.sweep's default (not imported: jax is not loaded for --help)
        help="points per compiled call",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def fail(command: str, message: str):
    raise UsageError(f"granfric {command}: error: {message}")


def params_from_args(args):
    import granfric as gf

    try:
        return gf.FrictionParams(alpha=args.alpha, b=args.b, F0=args.F0, F1=args.F1, n=args.n)
    except ValueError as exc:
        fail(args.command, str(exc))


def check_positive(args, **values) -> None:
    for flag, value in values.items():
        if not value > 0:
            fail(args.command, f"--{flag} = {value!r} must be > 0")


def check_speeds(args) -> None:
    check_positive(args, **{"V-min": args.V_min, "V-max": args.V_max, "g": args.g})
    if args.V_min >= args.V_max:
        fail(args.command, f"--V-min = {args.V_min!r} m/s must be < --V-max = {args.V_max!r} m/s")
    if args.n_V < 2:
        fail(args.command, f"--n-V = {args.n_V} must be >= 2")
    if args.chunk_size < 1:
        fail(args.command, f"--chunk-size = {args.chunk_size} must be >= 1")


def check_out(args, allowed, *, check_exists: bool = True) -> Path:
    out = Path(args.out)
    if out.suffix.lower() not in allowed:
        fail(
            args.command,
            f"--out {args.out!r}: unknown extension {out.suffix or '(none)'!r}; "
            f"expected one of {', '.join(allowed)}",
        )
    if not check_exists:  # another process writes it
        return out
    return check_output_path(out, force=args.force, prog=f"granfric {args.command}")


def check_output_path(
    path: str | Path, *, force: bool, prog: str, folder: bool = False, empty: bool = False
) -> Path:
    """Refuse an output path that cannot or must not be written, on one line (exit 2).

    Args:
        path: the output file (or, with ``folder``, the output folder).
        force: whether the user passed --force (an existing file, or a non-empty folder
            when ``empty``, may then be replaced).
        prog: the command's name for the message, e.g. ``"granfric simulate"``.
        folder: ``path`` is a folder the command writes files into.
        empty: with ``folder``: an existing non-empty folder needs --force.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        UsageError: ``path`` (or a folder above it) is a file where a folder is needed, is a
            folder where a file is needed, exists without --force, or the nearest existing
            folder above it is not writable.
    """
    path = Path(path)

    def fail(why: str):
        raise UsageError(f"{prog}: error: cannot write {path}: {why}")

    if path.exists() or path.is_symlink():
        if folder and not path.is_dir():
            fail("it exists and is not a folder")
        if not folder and path.is_dir():
            fail("it is a folder; expected a file name")
        if not force and (not folder or (empty and any(path.iterdir()))):
            what = "exists and is not empty" if folder else "exists"
            fail(f"it {what}; pass --force to overwrite it")
    parent = path if folder and path.is_dir() else path.parent
    while not parent.exists():
        if parent.is_symlink():
            fail(f"{parent} is a broken link")
        parent = parent.parent
    if not parent.is_dir():
        fail(f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        fail(f"folder {parent} is not writable")
    return path
