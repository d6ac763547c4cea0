"""``granfric data import-wpd``: add a WebPlotDigitizer export to a dataset."""

from __future__ import annotations

from ._common import UsageError, check_output_path, finite_float


def add_parser(sub) -> None:
    p = sub.add_parser("data", help="manage datasets", description="Manage datasets.")
    dsub = p.add_subparsers(dest="data_command", required=True, parser_class=type(p))
    imp = dsub.add_parser(
        "import-wpd",
        help="copy a WebPlotDigitizer CSV export into a dataset",
        description="Copy a WebPlotDigitizer CSV export into DATASET_DIR and append its "
        "manifest entry (the dataset is created if needed).",
    )
    imp.add_argument("export", metavar="EXPORT.csv")
    imp.add_argument("--into", required=True, metavar="DATASET_DIR")
    imp.add_argument("--kind", required=True)
    imp.add_argument("--x-unit", required=True)
    imp.add_argument("--y-unit", required=True)
    imp.add_argument("--k", type=finite_float, required=True, help="spring constant, N/m")
    imp.add_argument("--M", type=finite_float, required=True, help="plate mass, kg")
    imp.add_argument("--V", type=finite_float, default=None, help="drive speed, m/s")
    imp.add_argument("--sigma", type=finite_float, default=None, help="y uncertainty, y unit")
    imp.add_argument("--note", default=None)
    imp.add_argument("--name", default=None, help="file name inside the dataset")
    imp.add_argument("--force", action="store_true", help="replace an existing file")
    imp.set_defaults(run=run_import, command="data import-wpd")
    syn = dsub.add_parser(
        "make-synthetic",
        help="write the synthetic stand-in dataset (every curve kind, paper parameters)",
        description="Write the synthetic dataset (fitting._synthetic) into DATASET_DIR.",
    )
    syn.add_argument("directory", metavar="DATASET_DIR")
    syn.add_argument("--seed", type=int, default=None, help="noise seed (default: the fixed one)")
    syn.add_argument("--force", action="store_true", help="overwrite existing files")
    syn.set_defaults(run=run_make_synthetic, command="data make-synthetic")


def run_import(args) -> int:
    from .._data import import_wpd

    check_output_path(args.into, force=args.force, prog="granfric data import-wpd", folder=True)
    try:
        path = import_wpd(
            args.export,
            args.into,
            kind=args.kind,
            x_unit=args.x_unit,
            y_unit=args.y_unit,
            k=args.k,
            M=args.M,
            V=args.V,
            sigma=args.sigma,
            note=args.note,
            force=args.force,
            file_name=args.name,
        )
    except (ValueError, OSError) as exc:
        raise UsageError(f"granfric data import-wpd: error: {exc}") from None
    print(f"imported {args.export} -> {path}")
    return 0


def run_make_synthetic(args) -> int:
    from granfric._io import OutputExistsError

    from .._data import SEED, make_synthetic

    check_output_path(
        args.directory,
        force=args.force,
        prog="granfric data make-synthetic",
        folder=True,
        empty=True,
    )
    try:
        path = make_synthetic(
            args.directory, seed=SEED if args.seed is None else args.seed, force=args.force
        )
    except OutputExistsError as exc:
        raise UsageError(f"granfric data make-synthetic: error: {exc}") from None
    print(f"wrote the synthetic dataset to {path}")
    return 0
