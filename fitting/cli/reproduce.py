"""``granfric reproduce``: fit the bundled curves, then draw every figure and write a report."""

from __future__ import annotations

import importlib.metadata
import json
import platform
import time
from pathlib import Path

import numpy as np

from ._common import UsageError, check_output_path

DEFAULT_DATA = Path("data") / "synthetic"
PACKAGES = (
    "granfric",
    "jax",
    "jaxlib",
    "diffrax",
    "equinox",
    "optimistix",
    "optax",
    "numpy",
    "matplotlib",
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="fit the bundled curves and draw all the paper's figures with a report",
        description="Fit alpha, b, F0, F1 to a dataset (default: the bundled data/synthetic), "
        "then write the paper's Figs 2-6 with the fitted and the paper's parameters, a figure "
        "of the fit, and report.json / report.md.",
    )
    p.add_argument(
        "--data",
        default=None,
        metavar="DATASET_DIR",
        help=f"dataset to fit (default: {DEFAULT_DATA})",
    )
    p.add_argument("--out", default="reproduce-out", metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help="reuse a non-empty output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(run=run, command="reproduce")


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _overlays(dataset, result, fitted):
    """Dataset curves matched to the paper's figure panels (SI units)."""
    import granfric as gf

    fig2, fig3, fig4, fig6 = {}, [], [], {"amplitude": [], "period": []}
    offsets = {n["file"]: n["value"] for n in result.nuisances if n["name"] == "t_offset"}
    for c in dataset.curves:
        if c.kind == "slip_velocity":
            fig3.append((c.x, c.y, f"data: {Path(c.file).stem}"))
        elif c.kind == "friction_velocity":
            fig4.append((c.x, c.y, f"data: {Path(c.file).stem}"))
        elif c.kind in ("period_vs_V", "amplitude_vs_V"):
            key = "period" if c.kind == "period_vs_V" else "amplitude"
            fig6[key].append((c.x, c.y, c.k))
        elif (
            c.kind in ("deflection_series", "position_series", "velocity_series")
            and abs(c.k - 134.7) < 1
            and c.V
            and abs(c.V - 113.33e-6) < 1e-7
        ):
            # Fold onto one period of the fitted model, aligned by the fitted time origin.
            period = float(gf.stick_slip_cycle(fitted, gf.Apparatus(k=c.k, M=c.M, V=c.V)).period)
            shifted = c.x - offsets.get(c.file, 0.0)
            t = shifted % period
            order = np.argsort(t)
            key = {"deflection_series": "dx", "position_series": "x", "velocity_series": "v"}[
                c.kind
            ]
            y = c.y
            if key == "x":  # the plate advances V T per cycle: undo it, then start at 0
                y = y - c.V * period * np.floor(shifted / period)
                y = y - np.min(y)
            y = y[order]
            fig2.setdefault(key, []).append((t[order], y, "data (one period, folded)"))
    return {"fig2": fig2, "fig3": fig3, "fig4": fig4}, fig6


def _fit_figure(problem, result, paper):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._report import _X_LABEL, _Y_LABEL

    n = len(problem.curves)
    cols = 3
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.0 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        if i >= n:
            ax.axis("off")
            continue
        c = problem.curves[i]
        x_label, xs = _X_LABEL.get(c.kind, ("time t (s)", 1.0))
        y_label, ys = _Y_LABEL[c.kind]
        xm, ym = problem.model_curve(result.theta, i)
        ax.plot(c.x * xs, c.y * ys, ".", ms=2.5, color="0.35", label="data")
        style = "o-" if c.kind in ("period_vs_V", "amplitude_vs_V") else "-"
        ax.plot(
            np.asarray(xm) * xs, np.asarray(ym) * ys, style, ms=2.5, lw=1.2, color="C3", label="fit"
        )
        if c.kind in ("period_vs_V", "amplitude_vs_V"):
            ax.set_xscale("log")
            if c.kind == "period_vs_V":
                ax.set_yscale("log")
        ax.set_xlabel(x_label, fontsize=8)
        ax.set_ylabel(y_label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(Path(c.file).stem, fontsize=8)
        if i == 0:
            ax.legend(fontsize=7)
    parts = []
    for name in result.free:
        err = result.stderr[name]
        err_txt = f" ± {err:.2g}" if err is not None else " (not identifiable)"
        parts.append(f"{name} = {result.params[name]:.4g}{err_txt} (paper {paper[name]:g})")
    fig.suptitle("Fit: " + ";  ".join(parts), fontsize=10)
    fig.tight_layout()
    return fig


def _markdown(report: dict) -> str:
    lines = [
        "# granfric reproduce",
        "",
        f"Dataset: `{report['dataset']}` ({report['fit']['n_points']} points, "
        f"hash `{report['dataset_hash'][:16]}…`). Time taken: {report['elapsed_s']:.1f} s.",
        "",
        "| parameter | fitted | stderr | identifiable | paper | unit |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    units = {"alpha": "1/s", "b": "kg/s", "F0": "Mg", "F1": "Mg", "n": ""}
    fit = report["fit"]
    for name, value in fit["params"].items():
        err = fit["stderr"].get(name)
        ident = fit["identifiable"].get(name)
        lines.append(
            f"| {name} | {value:.6g} | {'—' if err is None else f'{err:.3g}'} | "
            f"{'fixed' if ident is None else ('yes' if ident else 'no')} | "
            f"{report['paper'][name]:g} | {units[name]} |"
        )
    lines += [
        "",
        f"Converged: {fit['converged']}; loss {fit['loss']:.6g}.",
        "",
        "## Residuals per curve",
        "",
        "| file | kind | points | rms (weighted) | rms (SI) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for c in fit["curves"]:
        lines.append(
            f"| {c['file']} | {c['kind']} | {c['n']} | {c['rms_weighted']:.3g} | {c['rms']:.3g} |"
        )
    lines += ["", "## Figures", ""]
    for name in report["figures"]:
        lines.append(f"- `{name}`")
    lines += ["", "## Versions", ""]
    for name, version in report["versions"].items():
        lines.append(f"- {name} {version}")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    start = time.perf_counter()
    import granfric as gf
    from granfric._io import atomic_write_text
    from granfric._params import paper_params_dict

    from .._data import DatasetError, dataset_hash, load_dataset

    data = Path(args.data) if args.data else DEFAULT_DATA
    if not (data / "dataset.toml").exists() and not data.name == "dataset.toml":
        hint = " (run from the repository root, or pass --data)" if args.data is None else ""
        raise UsageError(f"granfric reproduce: error: no dataset at {data}{hint}")
    out = check_output_path(
        args.out, force=args.force, prog="granfric reproduce", folder=True, empty=True
    )
    try:
        dataset = load_dataset(data)
    except DatasetError as exc:
        raise UsageError(f"granfric reproduce: error: {exc}") from None

    def log(text):
        if not args.quiet:
            print(text, flush=True)

    from .._optimise import fit
    from .._problem import FitProblem
    from .._report import write_report
    from .figures import draw_figures

    log(f"granfric reproduce: fitting {len(dataset.curves)} curves from {data}")
    problem = FitProblem(dataset, ("alpha", "b", "F0", "F1"), None, method="exact")
    result = fit(dataset, problem=problem, progress=not args.quiet)
    log(
        f"  fit done in {result.elapsed_s:.1f} s: "
        + ", ".join(f"{k} = {v:.4g}" for k, v in result.params.items() if k in result.free)
    )
    out.mkdir(parents=True, exist_ok=True)
    write_report(out / "fit", problem, result, data, force=True)

    paper = paper_params_dict()
    fitted = gf.FrictionParams(**{k: result.params[k] for k in ("alpha", "b", "F0", "F1", "n")})
    overlays, fig6_data = _overlays(dataset, result, fitted)
    figures = []
    for tag, label, params in (
        ("_fitted", "the fitted", fitted),
        ("_paper", "the paper's", gf.FrictionParams.paper()),
    ):
        log(f"  figures with {label} parameters:")
        written = draw_figures(
            params,
            out,
            formats=("png", "pdf"),
            force=True,
            tag=tag,
            overlays=overlays,
            fig6_data=fig6_data,
            log=log,
        )
        figures += [p.name for p in written]
    fig = _fit_figure(problem, result, paper)
    figures += [p.name for p in gf.save_figure(fig, out / "fit_curves", force=True)]

    report = {
        "dataset": str(data),
        "dataset_hash": dataset_hash(data),
        "fit": result.as_json(),
        "paper": paper,
        "figures": figures,
        "elapsed_s": time.perf_counter() - start,
        "versions": _versions(),
    }
    atomic_write_text(
        out / "report.json", json.dumps(report, indent=2, allow_nan=False) + "\n", force=True
    )
    atomic_write_text(out / "report.md", _markdown(report), force=True)
    log(
        f"  report: {out / 'report.md'}, {out / 'report.json'}; "
        f"{len(figures)} figure files; total {report['elapsed_s']:.1f} s"
    )
    return 0
