"""Fit reports: the readable table, report.json, provenance.json and one plot per curve."""

from __future__ import annotations

import datetime
import io
import json
from pathlib import Path

import numpy as np

from ._problem import PARAM_UNITS

_Y_LABEL = {
    "deflection_series": ("spring deflection δx (µm)", 1e6),
    "force_series": ("spring force k δx / (M g)", 1.0),
    "position_series": ("plate position x (µm)", 1e6),
    "velocity_series": ("plate velocity dx/dt (mm/s)", 1e3),
    "slip_velocity": ("plate velocity dx/dt (mm/s)", 1e3),
    "friction_velocity": ("friction F / (M g)", 1.0),
    "period_vs_V": ("period T (s)", 1.0),
    "amplitude_vs_V": ("amplitude of δx (µm)", 1e6),
}
_X_LABEL = {
    "slip_velocity": ("time since slip onset τ (ms)", 1e3),
    "friction_velocity": ("plate velocity dx/dt (mm/s)", 1e3),
    "period_vs_V": ("drive speed V (µm/s)", 1e6),
    "amplitude_vs_V": ("drive speed V (µm/s)", 1e6),
}


def table(result) -> str:
    """Readable summary: value ± stderr with units, the paper's value beside it."""
    from granfric._params import paper_params_dict

    paper = paper_params_dict()
    lines = [
        f"granfric fit: {result.n_points} points, method {result.settings['method']}, "
        f"optimizer {result.settings['optimizer']}, loss {result.settings['loss']}",
        f"  {'param':<6} {'value':>12}   {'stderr':>10}  {'unit':<5} {'paper':>8}",
    ]
    for name in result.free:
        err = result.stderr[name]
        err_txt = f"± {err:.3g}" if err is not None else "not identifiable"
        lines.append(
            f"  {name:<6} {result.params[name]:>12.6g}   {err_txt:>10}  {PARAM_UNITS[name]:<5} "
            f"{paper[name]:>8g}"
        )
    fixed = [n for n in result.params if n not in result.free]
    if fixed:
        lines.append("  fixed: " + ", ".join(f"{n} = {result.params[n]:g}" for n in fixed))
    lines.append(
        f"  loss {result.loss:.6g}, converged {result.converged}, {result.iterations} iterations, "
        f"|grad| {result.grad_norm:.2g}, s^2 {result.uncertainty['s2']:.3g}"
    )
    lines.append("  per curve (rms of weighted residuals; rms in SI y units):")
    for c in result.curves:
        lines.append(
            f"    {c['file']:<34} {c['kind']:<18} n={c['n']:<5} "
            f"rms_w {c['rms_weighted']:.3g}  rms {c['rms']:.3g}"
        )
    return "\n".join(lines)


def plot_curve(problem, result, index: int) -> bytes:
    """PNG bytes: data and fitted model of one curve, axes labelled with units."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = problem.curves[index]
    x_label, x_scale = _X_LABEL.get(c.kind, ("time t (s)", 1.0))
    y_label, y_scale = _Y_LABEL[c.kind]
    xm, ym = problem.model_curve(result.theta, index)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(c.x * x_scale, c.y * y_scale, ".", ms=3, color="0.3", label="data")
    style = "o-" if c.kind in ("period_vs_V", "amplitude_vs_V") else "-"
    ax.plot(
        np.asarray(xm) * x_scale,
        np.asarray(ym) * y_scale,
        style,
        ms=3,
        lw=1.2,
        color="C3",
        label="fitted model",
    )
    if c.kind in ("period_vs_V", "amplitude_vs_V"):
        ax.set_xscale("log")
        if c.kind == "period_vs_V":
            ax.set_yscale("log")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(f"{c.file} ({c.kind})", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def write_report(out_dir, problem, result, dataset_path, *, force: bool = False) -> Path:
    """Write report.json, provenance.json and one PNG per curve into ``out_dir``.

    Refuses (FileExistsError) an existing non-empty directory unless ``force``.
    """
    plots = {}
    for i, c in enumerate(problem.curves):
        name = f"fit_{i:02d}_{Path(c.file).name.split('.')[0]}.png"
        plots[name] = plot_curve(problem, result, i)
    report = result.as_json()
    report["plots"] = list(plots)
    return write_report_files(out_dir, report, plots, dataset_path, result, force=force)


def write_report_files(out_dir, report: dict, plots: dict, dataset_path, result, *, force=False):
    """The files of a fit report, in one atomic batch: the plots (name → PNG bytes), then
    report.json (``report``) and provenance.json (dataset, its hash, the granfric version,
    ``result.settings``, the time and ``result.elapsed_s``).

    Refuses (FileExistsError) an existing non-empty directory unless ``force``.
    """
    import granfric as gf
    from granfric._io import atomic_write_files

    from ._data import dataset_hash

    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        raise FileExistsError(f"{out} exists and is not empty; pass --force to overwrite it")
    provenance = dict(
        dataset=str(dataset_path),
        dataset_hash=dataset_hash(dataset_path),
        granfric_version=gf.__version__,
        settings=result.settings,
        time=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        elapsed_s=result.elapsed_s,
    )
    files = [(out / name, data) for name, data in plots.items()]
    files.append(
        (out / "report.json", (json.dumps(report, indent=2, allow_nan=False) + "\n").encode())
    )
    files.append((out / "provenance.json", (json.dumps(provenance, indent=2) + "\n").encode()))
    atomic_write_files(files, force=True)
    return out
