"""Figures of the stick-slip → steady-sliding transition: phase diagram and Fig 6 curves.

matplotlib is imported inside the functions (``import granfric`` stays light) and figures
are made with ``matplotlib.figure.Figure`` directly rather than ``pyplot``: that needs no
GUI backend and leaves the user's backend and pyplot's figure list alone, so the functions
work the same in a headless job, a test and a notebook (where the returned Figure displays
itself).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ._critical import critical_velocity
from ._io import OutputExistsError, atomic_write_files
from ._params import Apparatus, FrictionParams
from ._results import REGIMES
from ._sweep import DEFAULT_CHUNK_SIZE, sweep

#: Colours of the regimes (``REGIMES`` order), then of points whose status is not ok.
REGIME_COLOURS = ("#3b6fb6", "#f2a93b", "#d9d9d9")
FAILED_COLOUR = "#c0392b"

#: V = V_c (1 − VC_OFFSET) is the last stick-slip point drawn on a transition curve.
VC_OFFSET = 1e-5  # sweeps (rtol 1e-7) place the regime boundary to ~1e-6 of V_c


class FigureExistsError(OutputExistsError):
    """A figure file exists and overwriting it was not requested."""


def _log_edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges, geometric midpoints between log-spaced centres (for pcolormesh)."""
    c = np.log(np.asarray(centres, dtype=float))
    if c.size == 1:
        return np.exp(np.array([c[0] - 0.5, c[0] + 0.5]))
    mid = 0.5 * (c[1:] + c[:-1])
    return np.exp(np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]]))


def _positive_sorted(name: str, values, unit: str) -> np.ndarray:
    arr = np.unique(np.asarray(values, dtype=float).ravel())
    if arr.size == 0 or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"{name} must be finite values > 0 ({unit}); got {values!r}")
    return arr


def critical_velocities(params: FrictionParams, M, k_values, g=9.81) -> np.ndarray:
    """V_c (m/s) for each spring constant in ``k_values`` (N/m): :func:`critical_velocity`."""
    return np.array([float(critical_velocity(params, float(k), M, g)) for k in k_values])


def plot_phase_diagram(
    params: FrictionParams,
    M: float,
    k_values,
    V_values,
    *,
    g: float = 9.81,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool = False,
):
    """Regime of the limit cycle over drive speed V and spring constant k, with V_c(k).

    Every (k, V) cell is coloured by :func:`granfric.sweep`'s regime (stick-slip,
    oscillatory stick-slip, steady sliding; red where the status is not ok) and the
    critical speed V_c(k) of :func:`granfric.critical_velocity` is drawn over it: the
    boundary of the steady-sliding region.

    Args:
        params: friction law.
        M: plate mass, kg.
        k_values: spring constants, N/m (sorted; best log-spaced: the axis is logarithmic).
        V_values: drive speeds, m/s (likewise).
        g: gravity, m/s².
        chunk_size, progress: passed to :func:`granfric.sweep`.

    Returns:
        A ``matplotlib.figure.Figure``; its ``granfric_data`` attribute holds the arrays
        drawn (``k``, ``V``, ``regime_code``, ``status``, ``Vc``).
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    k = _positive_sorted("k_values", k_values, "N/m")
    V = _positive_sorted("V_values", V_values, "m/s")
    cycle = sweep(
        params,
        Apparatus(k=k[:, None], M=M, V=V[None, :], g=g),
        chunk_size=chunk_size,
        progress=progress,
    )
    code = np.where(cycle.status == 0, cycle.regime_code, len(REGIMES))
    Vc = critical_velocities(params, M, k, g)

    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.add_subplot()
    cmap = ListedColormap([*REGIME_COLOURS, FAILED_COLOUR])
    norm = BoundaryNorm(np.arange(len(REGIMES) + 2) - 0.5, cmap.N)
    ax.pcolormesh(_log_edges(V), _log_edges(k), code, cmap=cmap, norm=norm, shading="flat")
    ax.plot(Vc, k, color="black", lw=1.8, label=r"$V_c(k)$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("drive speed $V$ (m/s)")
    ax.set_ylabel("spring constant $k$ (N/m)")
    ax.set_title(f"Regimes of the limit cycle, $M$ = {M * 1e3:g} g")
    handles = [
        Patch(facecolor=c, edgecolor="0.4", label=name.replace("-", " "))
        for c, name in zip(REGIME_COLOURS, REGIMES, strict=True)
    ]
    if np.any(code == len(REGIMES)):
        handles.append(Patch(facecolor=FAILED_COLOUR, edgecolor="0.4", label="not solved"))
    handles.append(ax.get_lines()[0])
    ax.legend(handles=handles, loc="upper left", framealpha=0.9, fontsize="small")
    fig.granfric_data = dict(
        k=k,
        V=V,
        regime_code=np.asarray(cycle.regime_code),
        status=np.asarray(cycle.status),
        Vc=Vc,
    )
    return fig


def plot_transition_curves(
    params: FrictionParams,
    M: float,
    k_values,
    V_values,
    *,
    g: float = 9.81,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool = False,
):
    """The paper's Fig 6: (a) amplitude of δx and (b) period of stick-slip against V.

    One curve per spring constant, over the drive speeds of ``V_values`` below V_c(k),
    ending at V = V_c (1 − 1e-6), marked with a circle: the last stick-slip cycle before
    steady sliding. The curve stops at a finite amplitude (the discontinuous transition).

    Args:
        params: friction law.
        M: plate mass, kg.
        k_values: spring constants, N/m (one curve each).
        V_values: drive speeds, m/s; speeds at or above V_c(k) are left out of that curve.
        g: gravity, m/s².
        chunk_size, progress: passed to :func:`granfric.sweep`.

    Returns:
        A ``matplotlib.figure.Figure`` with two axes; ``granfric_data`` holds, per k, the
        arrays drawn (``V``, ``amplitude``, ``period``) and their ``colour``, and ``Vc``.
    """
    from matplotlib.figure import Figure

    k = _positive_sorted("k_values", k_values, "N/m")
    V = _positive_sorted("V_values", V_values, "m/s")
    Vc = critical_velocities(params, M, k, g)
    # One sweep over every curve's points (the grid plus each end point at V_c).
    end = np.where(np.isfinite(Vc), Vc * (1 - VC_OFFSET), V[-1])
    k_pts = np.concatenate([np.repeat(k, V.size), k])
    V_pts = np.concatenate([np.tile(V, k.size), end])
    cycle = sweep(
        params,
        Apparatus(k=k_pts, M=M, V=V_pts, g=g),
        chunk_size=chunk_size,
        progress=progress,
    )
    n_grid = k.size * V.size
    amplitude = np.asarray(cycle.amplitude)
    period = np.asarray(cycle.period)

    fig = Figure(figsize=(10.0, 4.6), layout="constrained")
    ax_amp, ax_per = fig.subplots(1, 2)
    colours = [f"C{i % 10}" for i in range(k.size)]
    data = {"Vc": Vc, "k": k, "curves": []}
    for i, (k_i, vc) in enumerate(zip(k, Vc, strict=True)):
        grid = slice(i * V.size, (i + 1) * V.size)
        keep = (V < vc) if np.isfinite(vc) else np.ones(V.size, bool)
        v_i = np.append(V[keep], end[i]) if np.isfinite(vc) else V[keep]
        amp_i = np.append(amplitude[grid][keep], amplitude[n_grid + i])
        per_i = np.append(period[grid][keep], period[n_grid + i])
        if not np.isfinite(vc):
            amp_i, per_i = amp_i[:-1], per_i[:-1]
        label = f"$k$ = {k_i:g} N/m"
        ax_amp.plot(v_i, amp_i * 1e6, color=colours[i], lw=1.5, label=label)
        ax_per.plot(v_i, per_i, color=colours[i], lw=1.5, label=label)
        if np.isfinite(vc):
            ax_amp.plot(vc, amp_i[-1] * 1e6, "o", mfc="white", mec=colours[i], mew=1.5)
            ax_per.plot(vc, per_i[-1], "o", mfc="white", mec=colours[i], mew=1.5)
        data["curves"].append(
            {"k": k_i, "V": v_i, "amplitude": amp_i, "period": per_i, "colour": colours[i]}
        )
    # A legend entry for the end markers.
    for ax in (ax_amp, ax_per):
        ax.plot([], [], "o", mfc="white", mec="black", mew=1.5, label="$V_c$ (stick-slip ends)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("drive speed $V$ (m/s)")
        ax.grid(True, which="major", color="0.9")
    ax_amp.set_ylabel(r"amplitude of $\delta x$, peak to peak (µm)")
    ax_per.set_ylabel("period $T$ (s)")
    ax_amp.set_title(f"(a) amplitude of the deflection, $M$ = {M * 1e3:g} g")
    ax_per.set_title(f"(b) period of stick-slip, $M$ = {M * 1e3:g} g")
    # One legend for both panels (same colours), below them: inside, it would cover a curve.
    handles, labels = ax_amp.get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncols=min(len(labels), 6),
        fontsize="small",
        frameon=False,
    )
    fig.granfric_data = data
    return fig


def save_figure(
    fig, path_without_suffix, formats=("png", "pdf"), *, force: bool = False, dpi: int = 150
) -> list[Path]:
    """Save ``fig`` as ``<path>.<format>`` for each format, atomically.

    Nothing is written if any target exists and ``force`` is false, so a refused call
    leaves no half-updated set of files.

    Args:
        fig: a matplotlib Figure.
        path_without_suffix: target path without extension (its folder is created).
        formats: file formats matplotlib can write ("png", "pdf", "svg", ...).
        force: overwrite existing files.
        dpi: resolution of raster formats.

    Returns:
        The paths written.

    Raises:
        FigureExistsError: a target exists and ``force`` is false.
        ValueError: a format matplotlib cannot write.
    """
    base = Path(path_without_suffix)
    supported = fig.canvas.get_supported_filetypes()
    formats = tuple(formats)
    if not formats:
        raise ValueError("formats is empty: give at least one, e.g. ('png',)")
    for fmt in formats:
        if fmt not in supported:
            raise ValueError(f"figure format {fmt!r} is not one of {sorted(supported)}")
    paths = [base.with_name(f"{base.name}.{fmt}") for fmt in formats]
    existing = [str(p) for p in paths if p.exists()]
    if existing and not force:
        raise FigureExistsError(f"{', '.join(existing)} exists; pass force=True to overwrite")
    rendered = []
    for fmt, path in zip(formats, paths, strict=True):
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=dpi)
        rendered.append((path, buf.getvalue()))
    return atomic_write_files(rendered, force=True)
