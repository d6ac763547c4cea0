"""``granfric figures``: the paper's simulation figures for a set of friction parameters."""

from __future__ import annotations

import time
from pathlib import Path

from ._common import UsageError, add_model_flags, check_output_path

FIGURE_NAMES = (
    "fig2_stick_slip",
    "fig3_slip_velocity",
    "fig4_friction_loop",
    "fig5_transition",
    "fig6_amplitude_period",
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "figures",
        help="draw the paper's figures (2-6) from simulation",
        description="Draw the paper's Figs 2-6 from simulation for the given friction "
        "parameters (default: the paper's), as PNG and PDF files in --out.",
    )
    add_model_flags(p, apparatus=False)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--formats", default="png,pdf", help="comma-separated: png, pdf")
    p.add_argument("--force", action="store_true", help="replace existing figure files")
    p.set_defaults(run=run, command="figures")


def parse_formats(text: str) -> tuple[str, ...]:
    formats = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    bad = [f for f in formats if f not in ("png", "pdf")]
    if not formats or bad:
        raise UsageError(f"granfric figures: error: --formats {text!r}: expected png and/or pdf")
    return formats


def _fig6(params, data=None):
    """Figure 6 (amplitude and period against V for four k); ``data``: per panel
    ("amplitude", "period") a list of (V, value, k) in SI units, drawn as open markers in
    the colour of the model curve of the same k (within 1 %), or else in a colour no curve
    has. The figure's own legend, below the panels, names the curves; each panel's legend
    names only its data."""
    import numpy as np

    import granfric as gf

    fig = gf.plot_transition_curves(
        params, 0.0109, [134.7, 500.0, 1077.0, 2000.0], np.geomspace(1e-6, 2e-2, 60)
    )
    if data:
        amp_ax, period_ax = fig.axes[0], fig.axes[1]
        curves = fig.granfric_data["curves"]
        for ax, key, scale in ((amp_ax, "amplitude", 1e6), (period_ax, "period", 1.0)):
            handles, spare = [], len(curves)
            for x, y, k in data.get(key, ()):
                same = [c["colour"] for c in curves if abs(c["k"] - k) <= 0.01 * k]
                if same:
                    colour = same[0]
                else:  # past the curves' colours in matplotlib's cycle
                    colour, spare = f"C{spare % 10}", spare + 1
                (line,) = ax.plot(
                    np.asarray(x) * _v_scale(ax),
                    np.asarray(y) * _y_scale(ax, scale),
                    "o",
                    ms=3.5,
                    mfc="none",
                    mec=colour,
                    label=f"data, $k$ = {k:g} N/m",
                )
                handles.append(line)
            if handles:
                ax.legend(handles=handles, fontsize=7)
    return fig


def _v_scale(ax):
    # plot_transition_curves labels its V axis in m/s or mm/s; follow its label.
    return 1e3 if "mm/s" in ax.get_xlabel() else (1e6 if "µm/s" in ax.get_xlabel() else 1.0)


def _y_scale(ax, default):
    label = ax.get_ylabel()
    if "µm" in label:
        return 1e6
    if "mm" in label and "/s" not in label:
        return 1e3
    if "(ms)" in label:
        return 1e3
    if "(s)" in label:
        return 1.0
    return default


def draw_figures(
    params,
    out: Path,
    *,
    formats=("png", "pdf"),
    force=False,
    tag="",
    overlays=None,
    fig6_data=None,
    log=print,
) -> list[Path]:
    """Draw Figs 2-6 for ``params`` into ``out`` (measured curves overlaid where given);
    returns the written files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import granfric as gf

    overlays = overlays or {}
    makers = {
        "fig2_stick_slip": lambda: gf.figure_2(params, overlay=overlays.get("fig2")),
        "fig3_slip_velocity": lambda: gf.figure_3(params, overlay=overlays.get("fig3")),
        "fig4_friction_loop": lambda: gf.figure_4(params, overlay=overlays.get("fig4")),
        "fig5_transition": lambda: gf.figure_5(params, overlay=overlays.get("fig5")),
        "fig6_amplitude_period": lambda: _fig6(params, fig6_data),
    }
    written = []
    for name in FIGURE_NAMES:
        start = time.perf_counter()
        fig = makers[name]()
        try:
            paths = gf.save_figure(fig, out / f"{name}{tag}", formats=formats, force=force)
        except FileExistsError as exc:
            raise UsageError(f"granfric: error: {exc}") from None
        finally:
            plt.close(fig)
        written.extend(Path(p) for p in paths)
        names = ", ".join(Path(p).name for p in paths)
        log(f"  {name}{tag}: {names} ({time.perf_counter() - start:.1f} s)")
    return written


def run(args) -> int:
    import granfric as gf

    out = check_output_path(args.out, force=args.force, prog="granfric figures", folder=True)
    formats = parse_formats(args.formats)
    try:
        params = gf.FrictionParams(alpha=args.alpha, b=args.b, F0=args.F0, F1=args.F1, n=args.n)
    except ValueError as exc:
        raise UsageError(f"granfric figures: error: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    print(f"granfric figures -> {out}")
    draw_figures(params, out, formats=formats, force=args.force)
    return 0
