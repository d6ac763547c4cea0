"""The paper's figures, from simulation, with measured curves overlaid where given.

Each function returns a matplotlib Figure (save it with :func:`save_figure`). Curves to
overlay are passed as arrays — ``overlay={"dx": [(t, dx, "label"), ...]}`` in SI units — so
this module knows nothing of dataset files; the ``granfric reproduce`` command matches
dataset curves to panels. Time origins of overlaid series are the caller's business.
"""

from __future__ import annotations

import numpy as np

from ._exact import simulate_exact, stick_slip_cycle
from ._params import Apparatus, FrictionParams
from ._profiles import first_slip_onset, friction_velocity_loop, slip_velocity_profile

#: The paper's Fig 3 shows several drive speeds whose values it does not list; these span
#: the stick-slip range at k = 135 N/m.
FIG3_SPEEDS = (20e-6, 50e-6, 113.33e-6, 250e-6, 500e-6)
FIG5_SPEEDS = (5.67e-6, 5.67e-3, 12.4e-3)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _overlay(ax, items, xscale=1.0, yscale=1.0):
    for x, y, label in items or ():
        ax.plot(np.asarray(x) * xscale, np.asarray(y) * yscale, "o", ms=3, mfc="none", label=label)


def _params_label(params: FrictionParams) -> str:
    return (
        f"α = {float(params.alpha):.4g} 1/s, b = {float(params.b):.3g} kg/s, "
        f"F0 = {float(params.F0):.3g} Mg, F1 = {float(params.F1):.3g} Mg"
    )


def figure_2(
    params: FrictionParams | None = None,
    apparatus: Apparatus | None = None,
    *,
    cycles: float = 3.0,
    overlay=None,
):
    """The paper's Fig 2: deflection δx(t), position x(t) and velocity ẋ(t).

    Default apparatus: k = 134.7 N/m, M = 10.9 g, V = 113.33 µm/s. The time axis starts at
    the first slip onset (the paper's t = 0).

    Args:
        params: friction law (default: the paper's).
        apparatus: the rig (default: the paper's Fig 2 case).
        cycles: how many periods to show.
        overlay: optional {"dx"|"x"|"v": [(t, y, label), ...]} in SI, t from a slip onset.
    """
    plt = _plt()
    params = params or FrictionParams.paper()
    apparatus = apparatus or Apparatus.paper_fig2()
    cycle = stick_slip_cycle(params, apparatus)
    onset = float(first_slip_onset(params, apparatus))
    span = cycles * float(cycle.period)
    t = np.linspace(0.0, span, 6000)
    # Dense sampling inside each slip so the fast part is drawn smoothly.
    slips = [
        n * float(cycle.period) + np.linspace(0, float(cycle.slip_duration), 300)
        for n in range(int(np.ceil(cycles)))
    ]
    t = np.unique(np.concatenate([t, *slips]))
    t = t[t <= span]
    traj = simulate_exact(params, apparatus, onset + t)
    x0 = float(np.asarray(traj.x)[0])
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7.5), constrained_layout=True)
    panels = [
        ("dx", np.asarray(traj.dx) * 1e6, "deflection δx (µm)", 1e6),
        ("x", (np.asarray(traj.x) - x0) * 1e6, "position x (µm)", 1e6),
        ("v", np.asarray(traj.v) * 1e3, "velocity dx/dt (mm/s)", 1e3),
    ]
    for ax, (key, y, label, scale), letter in zip(axes, panels, "abc", strict=True):
        ax.plot(t, y, lw=1.2, label="model")
        _overlay(ax, (overlay or {}).get(key), 1.0, scale)
        ax.set_ylabel(label)
        ax.set_title(f"({letter})", loc="left", fontsize=10)
        ax.grid(alpha=0.3)
        if (overlay or {}).get(key):
            ax.legend(fontsize=8)
    axes[-1].set_xlabel("time since the first slip t (s)")
    fig.suptitle(
        f"Stick-slip at k = {float(apparatus.k):g} N/m, M = {float(apparatus.M) * 1e3:g} g, "
        f"V = {float(apparatus.V) * 1e6:g} µm/s\n{_params_label(params)}",
        fontsize=10,
    )
    return fig


def figure_3(
    params: FrictionParams | None = None,
    *,
    k: float = 135.0,
    M: float = 0.0109,
    speeds=FIG3_SPEEDS,
    overlay=None,
):
    """The paper's Fig 3: plate velocity during a slip for several drive speeds.

    The profile hardly depends on V (Nasuno et al. Fig 11), because the fluidization
    proceeds independently of the plate once the slip has begun.

    Args:
        params: friction law (default: the paper's).
        k, M: spring constant (N/m) and plate mass (kg).
        speeds: drive speeds V, m/s.
        overlay: optional [(tau, v, label), ...] in SI.
    """
    plt = _plt()
    params = params or FrictionParams.paper()
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    longest = 0.0
    for V in speeds:
        apparatus = Apparatus(k=k, M=M, V=V)
        slip = float(stick_slip_cycle(params, apparatus).slip_duration)
        longest = max(longest, slip)
        tau = np.linspace(0.0, 1.15 * slip, 500)
        v = np.asarray(slip_velocity_profile(params, apparatus, tau))
        ax.plot(tau * 1e3, v * 1e3, label=f"V = {V * 1e6:g} µm/s")
    _overlay(ax, overlay, 1e3, 1e3)
    ax.set_xlabel("time since the slip began τ (ms)")
    ax.set_ylabel("plate velocity dx/dt (mm/s)")
    ax.set_title(
        f"Slip velocity, k = {k:g} N/m, M = {M * 1e3:g} g\n{_params_label(params)}", fontsize=10
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def early_slip_asymptote(params: FrictionParams, apparatus: Apparatus, v):
    """The paper's early-slip friction, F ≈ F_max + b ẋ − (3 M √F1 α)^(2/3) ẋ^(2/3), in N.

    Valid for V k/(F1 α²) ≪ t ≪ 1/α (F_max and F1 in N here).
    """
    weight = float(apparatus.M) * float(apparatus.g)
    F1 = float(params.F1) * weight
    F_max = (float(params.F0) + float(params.F1)) * weight
    v = np.asarray(v, dtype=float)
    return (
        F_max
        + float(params.b) * v
        - (3 * float(apparatus.M) * np.sqrt(F1) * float(params.alpha)) ** (2 / 3) * v ** (2 / 3)
    )


def figure_4(
    params: FrictionParams | None = None, apparatus: Apparatus | None = None, *, overlay=None
):
    """The paper's Fig 4: friction over weight against velocity — the hysteresis loop.

    Drawn with the early-slip asymptote F ≈ F_max + b ẋ − (3M√F1 α)^(2/3) ẋ^(2/3).

    Args:
        params: friction law (default: the paper's).
        apparatus: default the Fig 2 case.
        overlay: optional [(v, F_over_Mg, label), ...] (v in m/s).
    """
    plt = _plt()
    params = params or FrictionParams.paper()
    apparatus = apparatus or Apparatus.paper_fig2()
    cycle = stick_slip_cycle(params, apparatus)
    loop = friction_velocity_loop(params, apparatus, cycle, num=800)
    fig, ax = plt.subplots(figsize=(7, 4.8), constrained_layout=True)
    v = np.asarray(loop.v_slip)
    ax.plot(v * 1e3, np.asarray(loop.F_slip), lw=1.5, label="model, slip")
    ax.plot(
        np.zeros_like(loop.F_stick),
        np.asarray(loop.F_stick),
        lw=2.5,
        color="C0",
        alpha=0.5,
        label="model, stick (dx/dt = 0)",
    )
    # The asymptote holds for t << 1/α, i.e. velocities below about
    # v(t = 1/α) = F1 g/(3 α) (from ẋ ≈ F1 α² t³/(3M)); draw it a little beyond.
    v_valid = float(params.F1) * float(apparatus.g) / (3 * float(params.alpha))
    v_early = np.linspace(0, 1.5 * v_valid, 200)
    weight = float(apparatus.M) * float(apparatus.g)
    ax.plot(
        v_early * 1e3,
        early_slip_asymptote(params, apparatus, v_early) / weight,
        "--",
        color="C3",
        label="early-slip asymptote",
    )
    _overlay(ax, overlay, 1e3, 1.0)
    ax.set_xlabel("plate velocity dx/dt (mm/s)")
    ax.set_ylabel("friction force / weight F/(M g)")
    ax.set_title(
        f"Friction-velocity loop, k = {float(apparatus.k):g} N/m, "
        f"M = {float(apparatus.M) * 1e3:g} g, "
        f"V = {float(apparatus.V) * 1e6:g} µm/s\n{_params_label(params)}",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def figure_5(
    params: FrictionParams | None = None,
    *,
    k: float = 1077.0,
    M: float = 0.0109,
    speeds=FIG5_SPEEDS,
    overlay=None,
):
    """The paper's Fig 5: deflection δx(t) at k = 1077 N/m for three drive speeds.

    (a) stick-slip at 5.67 µm/s, (b) oscillatory stick-slip at 5.67 mm/s, (c) steady
    sliding at 12.4 mm/s, shown after the start-up transient (t > 0.5 s) as in the paper.

    Args:
        overlay: optional {index: [(t, dx, label), ...]} in SI.
    """
    plt = _plt()
    params = params or FrictionParams.paper()
    fig, axes = plt.subplots(
        len(speeds), 1, figsize=(7, 2.6 * len(speeds)), constrained_layout=True
    )
    for i, (ax, V) in enumerate(zip(np.atleast_1d(axes), speeds, strict=True)):
        apparatus = Apparatus(k=k, M=M, V=V)
        cycle = stick_slip_cycle(params, apparatus)
        onset = float(first_slip_onset(params, apparatus))
        if np.isfinite(float(cycle.period)):
            span = 3 * float(cycle.period)
            t = np.linspace(0.0, span, 4000)
            t = np.unique(
                np.concatenate(
                    [t]
                    + [
                        n * float(cycle.period) + np.linspace(0, float(cycle.slip_duration), 200)
                        for n in range(3)
                    ]
                )
            )
            t = t[t <= span]
            traj = simulate_exact(params, apparatus, onset + t)
            shown, xlabel = t, "time since the first slip t (s)"
        else:
            t = np.linspace(0.5, 0.8, 2000)
            traj = simulate_exact(params, apparatus, onset + t)
            shown, xlabel = t, "time since the first slip t (s)"
        ax.plot(shown, np.asarray(traj.dx) * 1e6, lw=1.2, label="model")
        _overlay(ax, (overlay or {}).get(i), 1.0, 1e6)
        ax.set_ylabel("deflection δx (µm)")
        ax.set_xlabel(xlabel)
        if not np.isfinite(float(cycle.period)):
            # Steady sliding: a fixed scale, so the flat line reads as flat.
            centre = float(cycle.dx_steady) * 1e6
            ax.set_ylim(centre - 5.0, centre + 5.0)
        ax.ticklabel_format(axis="y", useOffset=False)
        speed = f"{V * 1e6:g} µm/s" if V < 1e-3 else f"{V * 1e3:g} mm/s"
        ax.set_title(f"({'abc'[i]}) V = {speed}: {cycle.regime}", loc="left", fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(f"k = {k:g} N/m, M = {M * 1e3:g} g; {_params_label(params)}", fontsize=10)
    return fig
