"""The nuisance start (``FitProblem.init_nuisances``) on data made by the independent scipy
reference (tests/reference.py, no granfric code), with known time and onset offsets.

At the true friction parameters the search must put each offset within one refined grid
cell of the truth: the time offsets of a velocity series (a short slip in a dense window,
the hardest to interpolate) and of a position series (drift V t and an unknown x origin),
and the onset offsets of slip velocity profiles digitised with a shifted onset.
"""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref
from test_fit_recovery import _write

from fitting import FitProblem
from fitting._problem import MIN_SHIFT_SAMPLES

TRUE = dict(alpha=90.0, b=0.6, F0=0.35, F1=0.30, n=2.0)
K, M, G, V = 134.7, 0.0109, 9.81, 113.33e-6
#: The data's time origin: data t = model t − ORIGIN.
ORIGIN = 11.3
#: Onset shift of each slip profile (data τ = true τ + SHIFT × slip duration), and its V.
SHIFTS = {5e-5: 0.12, 3e-4: -0.2}
GRID, REFINE = 96, 12


def _dataset(tmp_path, n):
    rng = np.random.default_rng(3)
    cyc = ref.reference_cycle(**TRUE, k=K, M=M, V=V)
    T = cyc["period"]
    onset = (TRUE["F0"] + TRUE["F1"]) * M * G / (K * V)
    curves = []
    # Velocity: a window of 0.1 T around the third slip onset, 300 samples.
    t = onset + 2 * T + np.linspace(-0.03 * T, 0.07 * T, n)
    v = ref.reference_trajectory(**TRUE, k=K, M=M, V=V, t=t)["v"]
    sigma = 0.01 * np.ptp(v)
    extra = dict(x_unit="s", y_unit="m/s", k=K, M=M, V=V, sigma=sigma)
    y = v + sigma * rng.standard_normal(v.size)
    curves.append(("velocity.csv", "velocity_series", t - ORIGIN, y, extra))
    # Position: 3 periods from an arbitrary phase, x origin arbitrary (+1 mm).
    t = onset + 0.41 * T + np.linspace(0.0, 3 * T, n)
    x = ref.reference_trajectory(**TRUE, k=K, M=M, V=V, t=t)["x"] + 1e-3
    sigma = 0.01 * np.ptp(x)
    extra = dict(x_unit="s", y_unit="m", k=K, M=M, V=V, sigma=sigma)
    position = (t - ORIGIN, x + sigma * rng.standard_normal(x.size))
    curves.append(("position.csv", "position_series", *position, extra))
    for v_drive, shift in SHIFTS.items():
        c = ref.reference_cycle(**TRUE, k=K, M=M, V=v_drive)
        tau = np.linspace(-0.05, 1.05, 120) * c["slip_duration"]
        t0 = (TRUE["F0"] + TRUE["F1"]) * M * G / (K * v_drive) + c["period"]
        v = ref.reference_trajectory(**TRUE, k=K, M=M, V=v_drive, t=t0 + tau)["v"]
        sigma = 0.01 * np.ptp(v)
        extra = dict(x_unit="s", y_unit="m/s", k=K, M=M, V=v_drive, sigma=sigma)
        y = v + sigma * rng.standard_normal(v.size)
        x = tau + shift * c["slip_duration"]
        curves.append((f"slip_{v_drive:g}.csv", "slip_velocity", x, y, extra))
    return _write(tmp_path, curves), T, onset, position


@pytest.mark.parametrize("n", [300, 60])
def test_init_nuisances_recovers_reference_offsets(tmp_path, n):
    """n points per series, 120 per profile: with n = 60 every curve is shorter than
    MIN_SHIFT_SAMPLES, and the model grid is evaluated in several passes."""
    ds, T, onset, (t_pos, x_pos) = _dataset(tmp_path, n)
    problem = FitProblem(ds, init=TRUE)
    theta = problem.init_nuisances(problem.theta0, grid=GRID, refine=REFINE)
    values = problem.nuisance_values(theta)
    found = {
        (problem.curves[nu.curve].file, nu.name): v
        for nu, v in zip(problem.nuisances, values, strict=True)
    }
    assert (problem.L < MIN_SHIFT_SAMPLES) == (n == 60)
    # A time offset is the data time of a model slip onset: onset − ORIGIN modulo T; the
    # refined cell is 2/(REFINE − 1) of a coarse one (T / GRID). Measured: 0.16 and 0.48
    # (n = 300), 0.16 and 0.52 (n = 60) of a refined cell for the series; at most 0.6 for
    # the profiles.
    cell = 2 * T / GRID / (REFINE - 1)
    for name in ("velocity.csv", "position.csv"):
        miss = (found[(name, "t_offset")] - (onset - ORIGIN) + T / 2) % T - T / 2
        assert abs(miss) <= cell, (name, miss, cell)
    # τ0 undoes the digitised onset's shift; its window is ±0.3 of the start's slip
    # duration (here the true one) on GRID points.
    for v_drive, shift in SHIFTS.items():
        c = ref.reference_cycle(**TRUE, k=K, M=M, V=v_drive)
        cell = 2 * 0.6 * c["slip_duration"] / GRID / (REFINE - 1)
        miss = found[(f"slip_{v_drive:g}.csv", "tau_offset")] + shift * c["slip_duration"]
        assert abs(miss) <= cell, (v_drive, miss, cell)
    # The x origin of the position series is the mean misfit at the found time offset c:
    # the model's x at data time t is V (t − c + onset + T) − dx(onset + T + (t − c) mod T)
    # + x0, here with the reference's dx.
    c = found[("position.csv", "t_offset")]
    phase = np.mod(t_pos - c, T)
    dx = ref.reference_trajectory(**TRUE, k=K, M=M, V=V, t=onset + T + phase)["dx"]
    want = float(np.mean(x_pos - (V * (t_pos - c + onset + T) - dx)))
    x0 = found[("position.csv", "x_offset")]
    assert abs(x0 - want) <= 5e-14, (x0, want)  # 8e-15 m measured
