"""The synthetic-recording generator (tests/recordings.py) against the reference solver.

The generator is test-suite truth for the event catalogue and the event fit, so it is held
against the independent reference (tests/reference.py) where they overlap (F1_sd = 0, no
creep: the deterministic limit cycle) and against the model's own statements elsewhere
(thresholds, continuity of the force, the creep bound).
"""

import math

import numpy as np
import pytest
from recordings import synthetic_recording
from reference import reference_cycle

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
FIG2 = dict(k=134.7, M=0.0109, V=113.33e-6)
G = 9.81


def test_deterministic_limit_cycle_matches_reference():
    rec = synthetic_recording(**PAPER, **FIG2, n_events=4)
    cyc = reference_cycle(**PAPER, **FIG2)
    ev = rec["events"]
    L = FIG2["M"] * G / FIG2["k"]
    for i in (1, 2, 3):  # from the first slip on the motion is periodic
        e = ev[i]
        pairs = {
            "period": (e["t_onset"] - ev[i - 1]["t_onset"], cyc["period"]),
            "slip_duration": (e["t_restick"] - e["t_onset"], cyc["slip_duration"]),
            "dx_restick": (e["F_restick"] * L, cyc["dx_restick"]),
            "dx_max": (e["F_peak"] * L, cyc["dx_max"]),
            "v_max": (e["v_peak"], cyc["v_max"]),
        }
        for name, (got, want) in pairs.items():
            # v_peak is read off a 4001-point grid of the slip: 1e-7 relative
            rtol = 1e-7 if name == "v_max" else 1e-9
            assert got == pytest.approx(want, rel=rtol), name
    assert ev[0]["F_onset"] == pytest.approx(PAPER["F0"] + PAPER["F1"], abs=1e-15)


def test_random_thresholds_and_continuity():
    rec = synthetic_recording(**PAPER, **FIG2, F1_sd=0.12, n_events=15, seed=5)
    F1s = rec["F1"]
    assert np.all(F1s > 0) and F1s.std() > 0.05
    immediate = 0
    prev_restick = PAPER["F0"]
    for e, F1_i in zip(rec["events"], F1s, strict=True):
        thr = PAPER["F0"] + F1_i
        if prev_restick >= thr:  # threshold already passed: slip at once from the re-stick
            immediate += 1
            assert e["F_onset"] == pytest.approx(prev_restick, abs=1e-12)
        else:
            assert e["F_onset"] == pytest.approx(thr, abs=1e-12)
        assert e["F_restick"] < e["F_onset"] <= e["F_peak"]
        assert e["t_onset"] <= e["t_peak"] < e["t_restick"]
        prev_restick = e["F_restick"]
    # (FH slips overshoot below F0, so a threshold below the re-stick force is rare: the
    # immediate-start branch is exercised where it occurs, not required here)
    assert immediate < len(F1s)
    # the sampled force is continuous: no step larger than the fastest slip can make
    t, F = rec["t"], rec["F_clean"]
    vmax = max(e["v_peak"] for e in rec["events"])
    max_step = (FIG2["k"] * (vmax + FIG2["V"]) / (FIG2["M"] * G)) / 2000.0
    assert np.max(np.abs(np.diff(F))) <= 1.01 * max_step
    # on the stick ramps F rises at k V / (M g)
    stick = np.ones(t.size, bool)
    for e in rec["events"]:
        stick &= ~((t >= e["t_onset"] - 1e-3) & (t <= e["t_restick"] + 1e-3))
    rate = FIG2["k"] * FIG2["V"] / (FIG2["M"] * G)
    slope = np.diff(F)[stick[1:] & stick[:-1]] * 2000.0
    assert slope == pytest.approx(np.full(slope.size, rate), rel=1e-9)


def test_creep_rounds_the_ramp_within_its_bound():
    c = 0.5
    rec = synthetic_recording(**PAPER, **FIG2, F1_sd=0.05, creep=c, n_events=6, seed=2)
    Mg = FIG2["M"] * G
    rate = FIG2["k"] * FIG2["V"] / Mg
    tau_c = 0.1 * PAPER["F1"] / rate
    bound = c * FIG2["V"] * tau_c * FIG2["k"] / Mg  # k X_c(onset) / (M g) at most
    t, F = rec["t"], rec["F_clean"]
    for prev, e, F1_i in zip(rec["events"][:-1], rec["events"][1:], rec["F1"][1:], strict=True):
        assert e["F_onset"] == pytest.approx(
            PAPER["F0"] + F1_i + PAPER["b"] * c * FIG2["V"] / Mg, abs=1e-12
        )
        m = (t > prev["t_restick"]) & (t < e["t_onset"])
        ramp = prev["F_restick"] + rate * (t[m] - prev["t_restick"])
        deficit = ramp - F[m]
        assert np.all(deficit >= -1e-12) and deficit.max() <= bound * (1 + 1e-9)
        assert deficit[-1] > 0.5 * bound  # the rounding is there, near its bound, at onset


def test_noise_and_spikes():
    rec = synthetic_recording(
        **PAPER, **FIG2, n_events=10, noise=0.002, spike_rate=0.01, spike_size=0.05, seed=1
    )
    r = rec["F"] - rec["F_clean"]
    spikes = np.abs(r) > 0.025
    assert 0.005 < spikes.mean() < 0.015
    assert not np.any(spikes[1:] & spikes[:-1])
    assert np.std(r[~spikes]) == pytest.approx(0.002, rel=0.05)
    assert math.isclose(np.median(np.abs(r[spikes])), 0.05, abs_tol=0.005)
