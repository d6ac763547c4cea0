"""Synthetic stand-in dataset: every curve kind, made by granfric at the paper's parameters.

``granfric data make-synthetic data/synthetic --force`` writes the CSVs and ``dataset.toml`` of
``data/synthetic``. Conditions follow the paper: its Fig 2 apparatus (k = 134.7 N/m,
M = 10.9 g, V = 113.33 µm/s) for the four time series and the friction–velocity loop
(Fig 4), three drive speeds for the slip velocity (Fig 3), and period and amplitude
against V at k = 134.7 and 1077 N/m below the critical speed (Fig 6). Noise is Gaussian
with a fixed seed: σ = 1 % of the curve's y range for the time series, slip velocities and
the loop (stated as ``sigma`` in the manifest), and 1 % of each value for the period and
amplitude curves (no ``sigma``: the fit's default is exactly that).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

SEED = 20240601
NOISE_FRACTION = 0.01
K2, M2, V2 = 134.7, 0.0109, 113.33e-6  # the paper's Fig 2
SLIP_SPEEDS = (40e-6, 113.33e-6, 400e-6)  # m/s, Fig 3 style
VS_V = np.geomspace(1e-5, 5e-3, 12)  # m/s, below V_c ~ 1.2e-2 m/s for both springs
VS_K = (134.7, 1077.0)
#: The data time of a series is the model time minus this (the origin is arbitrary).
TIME_ORIGIN = 3.7  # s


def _csv(x, y, header):
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([x, y]), delimiter=",", header=header, comments="", fmt="%.10g")
    return buf.getvalue()


def make_curves(seed: int = SEED):
    """The synthetic curves as a list of (file, manifest entry dict, x, y) in file units."""
    import jax

    import granfric as gf

    rng = np.random.default_rng(seed)
    p = gf.FrictionParams.paper()
    app = gf.Apparatus(k=K2, M=M2, V=V2)
    cycle = gf.stick_slip_cycle(p, app)
    T = float(cycle.period)
    onset = float(gf.first_slip_onset(p, app))
    out = []

    def noisy(y, absolute=True):
        if absolute:
            sigma = NOISE_FRACTION * float(np.ptp(y))
            return y + sigma * rng.standard_normal(y.size), sigma
        return y * (1 + NOISE_FRACTION * rng.standard_normal(y.size)), None

    base = dict(k=K2, M=M2, V=V2)
    # Time series: 3 periods of 300 samples (velocity: a 0.25 s window around one slip).
    windows = {
        "deflection_series": (onset + 0.4 * T, 3.0 * T, 300, "um", 1e6, "dx"),
        "force_series": (onset + 1.7 * T, 3.0 * T, 300, "1", None, "F"),
        "position_series": (onset + 0.9 * T, 3.0 * T, 300, "um", 1e6, "x"),
        "velocity_series": (onset + 2 * T - 0.08, 0.25, 300, "mm/s", 1e3, "v"),
    }
    for kind, (t0, length, num, y_unit, scale, field) in windows.items():
        t = t0 + np.linspace(0.0, length, num)
        traj = gf.simulate_exact(p, app, t)
        y = np.asarray(getattr(traj, "dx" if field in ("dx", "F") else field))
        if field == "F":
            y = K2 * y / (M2 * 9.81)
        else:
            y = y * scale
        y, sigma = noisy(y)
        file = f"{kind}_fig2.csv"
        entry = dict(file=file, kind=kind, x_unit="s", y_unit=y_unit, **base, sigma=sigma)
        entry["note"] = (
            f"synthetic: granfric simulate_exact at the paper's parameters, Fig 2 apparatus; "
            f"time origin arbitrary (data t = model t - {TIME_ORIGIN} s); "
            "Gaussian noise 1% of range"
        )
        out.append((file, entry, t - TIME_ORIGIN, y))
    # Slip velocity at three drive speeds.
    for V in SLIP_SPEEDS:
        a = gf.Apparatus(k=K2, M=M2, V=V)
        c = gf.stick_slip_cycle(p, a)
        tau = np.linspace(0.0, 1.15 * float(c.slip_duration), 100)
        v = np.asarray(gf.slip_velocity_profile(p, a, tau)) * 1e3
        v, sigma = noisy(v)
        file = f"slip_velocity_V{V * 1e6:.0f}um.csv"
        entry = dict(file=file, kind="slip_velocity", x_unit="ms", y_unit="mm/s", k=K2, M=M2, V=V)
        entry.update(
            sigma=sigma,
            note="synthetic: granfric slip_velocity_profile at the paper's "
            "parameters (Fig 3 conditions); Gaussian noise 1% of range",
        )
        out.append((file, entry, tau * 1e3, v))
    # Friction-velocity loop: slip branch (150 points) and stick branch (20 points).
    loop = gf.friction_velocity_loop(p, app, cycle, num=150)
    v = np.r_[np.asarray(loop.v_slip), np.zeros(20)]
    F = np.r_[np.asarray(loop.F_slip), np.asarray(loop.F_stick)[:: 150 // 20][:20]]
    F, sigma = noisy(F)
    entry = dict(
        file="friction_velocity_fig4.csv",
        kind="friction_velocity",
        x_unit="mm/s",
        y_unit="1",
        **base,
        sigma=sigma,
    )
    entry["note"] = (
        "synthetic: granfric friction_velocity_loop at the paper's parameters "
        "(Fig 4 conditions); Gaussian noise 1% of the F range on F only, v exact"
    )
    out.append(("friction_velocity_fig4.csv", entry, v * 1e3, F))
    # Period and amplitude against V.
    for k in VS_K:
        apps = gf.Apparatus(
            k=np.full(VS_V.size, k), M=np.full(VS_V.size, M2), V=VS_V, g=np.full(VS_V.size, 9.81)
        )
        cyc = jax.vmap(lambda a: gf.stick_slip_cycle(p, a))(apps)
        for kind, field, unit, scale in (
            ("period_vs_V", "period", "s", 1.0),
            ("amplitude_vs_V", "amplitude", "um", 1e6),
        ):
            y, _ = noisy(np.asarray(getattr(cyc, field)) * scale, absolute=False)
            file = f"{kind}_k{k:g}.csv"
            entry = dict(file=file, kind=kind, x_unit="um/s", y_unit=unit, k=k, M=M2)
            entry["note"] = (
                "synthetic: granfric stick_slip_cycle at the paper's parameters "
                "(Fig 6 conditions); Gaussian noise 1% of each value (no sigma)"
            )
            out.append((file, entry, VS_V * 1e6, y))
    return out


def _toml_value(value):
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(value))


def make_synthetic(directory: str | Path, *, seed: int = SEED, force: bool = False) -> Path:
    """Write the synthetic dataset into ``directory`` (CSV files and ``dataset.toml``)."""
    import granfric as gf
    from granfric._io import atomic_write_text
    from granfric._params import paper_params_dict

    directory = Path(directory)
    curves = make_curves(seed)
    truth = paper_params_dict()
    lines = [
        "# Synthetic stand-in data: made by granfric at the paper's parameters (see README.md).",
        "# Regenerate: granfric data make-synthetic data/synthetic --force",
        'title = "Synthetic stick-slip curves of every kind (granfric, paper parameters)"',
        f'reference = "synthetic: fitting.make_synthetic (granfric {gf.__version__}), seed {seed}"',
        "",
        "[provenance]",
        'generator = "fitting.make_synthetic"',
        f"seed = {seed}",
        f"noise_fraction = {NOISE_FRACTION}",
        f"time_origin_s = {TIME_ORIGIN}",
        "[provenance.true_params]",
    ]
    lines += [f"{name} = {value!r}" for name, value in truth.items()]
    for file, entry, x, y in curves:
        header = "x,y"
        atomic_write_text(directory / file, _csv(x, y, header), force=force)
        lines += ["", "[[curves]]"]
        for key in ("file", "kind", "x_unit", "y_unit", "k", "M", "V", "sigma", "note"):
            if entry.get(key) is not None:
                lines.append(f"{key} = {_toml_value(entry[key])}")
    atomic_write_text(directory / "dataset.toml", "\n".join(lines) + "\n", force=force)
    return directory
