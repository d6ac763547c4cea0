"""Recovery of friction parameters from data made by the independent scipy reference.

The data come from tests/reference.py (no granfric code), at parameters well away from the
paper's, with 1 % Gaussian noise; the fit starts from the paper's values.
"""

from __future__ import annotations

import numpy as np
import reference as ref

import fitting
from fitting import fit

TRUE = dict(alpha=90.0, b=0.6, F0=0.35, F1=0.30, n=2.0)
M = 0.0109
G = 9.81


def _write(tmp_path, curves):
    lines = ['title = "reference-solver test data"', 'reference = "tests/reference.py"']
    for name, kind, x, y, extra in curves:
        np.savetxt(tmp_path / name, np.column_stack([x, y]), delimiter=",", fmt="%.12g")
        lines += ["", "[[curves]]", f'file = "{name}"', f'kind = "{kind}"']
        lines += [
            f"{key} = {float(value)!r}" if not isinstance(value, str) else f'{key} = "{value}"'
            for key, value in extra.items()
        ]
    (tmp_path / "dataset.toml").write_text("\n".join(lines) + "\n")
    return fitting.load_dataset(tmp_path)


def _slip_velocity(rng, k, V, num=120):
    t_onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (k * V)
    cyc = ref.reference_cycle(**TRUE, k=k, M=M, V=V)
    tau = np.linspace(0.0, 1.1 * cyc["slip_duration"], num)
    v = ref.reference_trajectory(**TRUE, k=k, M=M, V=V, t=t_onset + tau)["v"]
    sigma = 0.01 * np.ptp(v)
    return tau, v + sigma * rng.standard_normal(num), sigma


def make_dataset(tmp_path, seed=7):
    rng = np.random.default_rng(seed)
    curves = []
    for k in (134.7, 1077.0):
        V = np.geomspace(1e-5, 1.5e-3, 10)
        cyc = [ref.reference_cycle(**TRUE, k=k, M=M, V=v) for v in V]
        period = np.array([c["period"] for c in cyc])
        amp = np.array([c["amplitude"] for c in cyc])
        assert np.all(np.isfinite(period))
        for kind, y in (("period_vs_V", period), ("amplitude_vs_V", amp)):
            y = y * (1 + 0.01 * rng.standard_normal(y.size))
            unit = "s" if kind == "period_vs_V" else "m"
            curves.append(
                (f"{kind}_{k:g}.csv", kind, V, y, dict(x_unit="m/s", y_unit=unit, k=k, M=M))
            )
    for V in (5e-5, 3e-4):
        tau, v, sigma = _slip_velocity(rng, 134.7, V)
        curves.append(
            (
                f"slip_{V:g}.csv",
                "slip_velocity",
                tau,
                v,
                dict(x_unit="s", y_unit="m/s", k=134.7, M=M, V=V, sigma=sigma),
            )
        )
    # A deflection series with an unknown time origin: 3 periods, 300 samples.
    k, V = 134.7, 113.33e-6
    cyc = ref.reference_cycle(**TRUE, k=k, M=M, V=V)
    t_onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (k * V)
    t = t_onset + 0.37 * cyc["period"] + np.linspace(0, 3 * cyc["period"], 300)
    dx = ref.reference_trajectory(**TRUE, k=k, M=M, V=V, t=t)["dx"]
    sigma = 0.01 * np.ptp(dx)
    dx = dx + sigma * rng.standard_normal(dx.size)
    curves.append(
        (
            "deflection.csv",
            "deflection_series",
            t - 11.3,
            dx,
            dict(x_unit="s", y_unit="m", k=k, M=M, V=V, sigma=sigma),
        )
    )
    return _write(tmp_path, curves)


def test_recovers_parameters_from_reference_data(tmp_path):
    ds = make_dataset(tmp_path)
    result = fit(ds)  # starts from the paper's values: alpha 147, b 0.392, F0 0.44, F1 0.22
    assert result.converged
    for name in ("alpha", "b", "F0", "F1"):
        got, want = result.params[name], TRUE[name]
        assert abs(got - want) <= 0.02 * want, f"{name}: fitted {got}, true {want}"
        assert result.identifiable[name]
        err = result.stderr[name]
        # the true value lies within 4 stderr, and the stderr is not absurdly small
        assert err is not None and abs(got - want) <= 4 * err + 1e-12, (name, got, want, err)
    # the time origin of the deflection series is found (data t = model t - 11.3 s)
    # (data t = model t - 11.3 s): the model reads data time t as the phase (t - t_offset)
    # mod T after a slip onset, so t_offset = t_onset - 11.3 s modulo the period.
    (off,) = [n for n in result.nuisances if n["name"] == "t_offset"]
    T = ref.reference_cycle(**TRUE, k=134.7, M=M, V=113.33e-6)["period"]
    t_onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (134.7 * 113.33e-6)
    miss = (off["value"] - (t_onset - 11.3) + T / 2) % T - T / 2
    assert abs(miss) <= 1e-3 * T, (off["value"], t_onset - 11.3, T)  # 1.1e-4 T measured
    assert {c["file"] for c in result.curves} == {c.file for c in ds.curves}
    assert all(c["rms_weighted"] < 1.5 for c in result.curves)
