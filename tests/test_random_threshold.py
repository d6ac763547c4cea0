"""Random-threshold slips (granfric._random_threshold) against the scipy reference.

Each event slips from rest at its own threshold (F0 + F1_i) M g, so each event is the
reference's periodic-cycle slip with F1 = F1_i: drop, duration, peak velocity, force peak
and trough, and the sampled force along the slip are compared event by event with
tests/reference.py, which shares no code with granfric. With F1_sd = 0 every event must
be the deterministic cycle's slip (same integration), to round-off.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_close_pairs
from reference import reference_cycle, slip_profile

import granfric as gf
from granfric import _random_threshold

PAPER = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0)
FIG2 = dict(k=134.7, M=0.0109, V=113.33e-6)
# Away from the paper: n = 1.5, weaker damping, heavier plate, stiffer spring.
OTHER = (dict(alpha=60.0, b=0.1, F0=0.5, F1=0.3, n=1.5), dict(k=500.0, M=0.02, V=5e-5))
N_EVENTS = 4  # one event count throughout: one compilation


@pytest.fixture(scope="module")
def fig2_events():
    p, a = gf.FrictionParams(**PAPER), gf.Apparatus(**FIG2)
    return p, a, gf.random_threshold_slips(p, a, jax.random.key(3), F1_sd=0.04, n_events=N_EVENTS)


def test_zero_spread_reproduces_the_cycle():
    p, a = gf.FrictionParams(**PAPER), gf.Apparatus(**FIG2)
    c = gf.stick_slip_cycle(p, a)
    ev = gf.random_threshold_slips(p, a, jax.random.key(0), F1_sd=0.0, n_events=4)
    assert ev.status.tolist() == [0, 0, 0, 0]
    weight_per_length = float(a.k / (a.M * a.g))  # converts deflection (m) to force (M g)
    pairs = {
        "period": (ev.recurrence[:-1], c.period),
        "amplitude": (ev.F_peak - ev.F_min, c.amplitude * weight_per_length),
        "F_peak": (ev.F_peak, c.dx_max * weight_per_length),
        "v_max": (ev.v_peak, c.v_max),
        "slip_duration": (ev.slip_duration, c.slip_duration),
        "stick_duration": (ev.stick_duration[1:], c.stick_duration),
        "F1_i": (ev.F1_i, PAPER["F1"]),
    }
    # Same slip integration: only the unit conversions' round-off differs.
    assert_close_pairs(pairs, rtol=1e-13)
    assert np.isnan(ev.recurrence[-1]) and np.isnan(ev.stick_duration[0])


def _reference_slips(F1_i, params, app):
    return [reference_cycle(**{**params, "F1": float(f)}, **app) for f in F1_i]


def test_each_slip_matches_reference(fig2_events):
    p, a, ev = fig2_events
    assert ev.status.tolist() == [0] * N_EVENTS
    assert float(jnp.std(ev.F1_i)) > 0.01  # the thresholds do differ
    refs = _reference_slips(ev.F1_i, PAPER, FIG2)
    to_F = FIG2["k"] / (FIG2["M"] * 9.81)
    dx_restick = np.array([r["dx_restick"] for r in refs])
    onset_ref = (PAPER["F0"] + np.asarray(ev.F1_i)) / to_F
    pairs = {
        "drop": (ev.drop, np.array([r["dx_max"] - r["dx_restick"] for r in refs]) * to_F),
        "F_peak": (ev.F_peak, np.array([r["dx_max"] for r in refs]) * to_F),
        "F_min": (ev.F_min, np.array([r["dx_min"] for r in refs]) * to_F),
        "F_restick": (ev.F_restick, dx_restick * to_F),
        "slip_duration": (ev.slip_duration, [r["slip_duration"] for r in refs]),
        "v_peak": (ev.v_peak, [r["v_max"] for r in refs]),
        # the stick in closed form: from the previous re-stick up to this threshold at V
        "stick_duration": (ev.stick_duration[1:], (onset_ref[1:] - dx_restick[:-1]) / FIG2["V"]),
    }
    # Measured agreement: <= 1e-10 relative (package tolerances 1e-10/1e-12).
    assert_close_pairs(pairs, rtol=1e-9, atol=1e-12)


def test_peak_time_is_the_deflection_maximum(fig2_events):
    p, a, ev = fig2_events
    refs = _reference_slips(ev.F1_i[:2], PAPER, FIG2)
    t0 = np.sqrt(FIG2["M"] / FIG2["k"])
    s_peak = [max(r["slip"].up, key=lambda su: su[1])[0] * t0 for r in refs]
    # Measured: 1.4e-9 relative (the peak is located by a root finder with rtol 1e-11 on a
    # flat maximum of δx, where the time is less sharply determined than the force).
    assert_close_pairs({"t_peak - t_onset": (ev.t_peak[:2] - ev.t_onset[:2], s_peak)}, rtol=1e-8)


@pytest.mark.parametrize("fs", [20000.0, 40000.0])
def test_sampled_recording_follows_reference_slips(fig2_events, fs):
    """At 20 kHz a slip has fewer than ``DENSE_FROM`` samples and its force is saved at each
    sample time; at 40 kHz more, and it is read from the solve's dense output."""
    p, a, ev = fig2_events
    t, F = gf.sample_recording(p, a, ev, fs)
    assert np.all(np.diff(t) > 0) and t.size == int(np.ceil(float(ev.t_restick[-1]) * fs))
    onset, restick = np.asarray(ev.t_onset), np.asarray(ev.t_restick)
    longest = max(int(np.sum((t >= t0) & (t < t1))) for t0, t1 in zip(onset, restick, strict=True))
    assert (longest >= _random_threshold.DENSE_FROM) == (fs > 20000.0), longest
    refs = _reference_slips(ev.F1_i, PAPER, FIG2)
    to_F = FIG2["k"] / (FIG2["M"] * 9.81)
    got, want = [], []
    for i, r in enumerate(refs):
        sel = (t >= float(ev.t_onset[i])) & (t < float(ev.t_restick[i]))
        assert sel.sum() > 100
        dx, _, _ = slip_profile(r, t[sel] - float(ev.t_onset[i]))
        got.append(F[sel]), want.append(dx * to_F)
    # Between slips the force is the stick ramp k V t/(M g) from the re-stick.
    stuck = (t > float(ev.t_restick[1])) & (t < float(ev.t_onset[2]))
    ramp = float(ev.F_restick[1]) + to_F * FIG2["V"] * (t[stuck] - float(ev.t_restick[1]))
    assert_close_pairs(
        {"slip force": (np.concatenate(got), np.concatenate(want)), "stick ramp": (F[stuck], ramp)},
        rtol=1e-9,  # measured 8.5e-11
    )


def test_dense_and_saved_slip_forces_agree_with_their_tangents():
    """A slip's force read from the solve's dense output (windows of ``DENSE_FROM`` samples
    or more) and saved at each time are the same interpolant of the same steps: equal to
    rounding, with their forward-mode derivatives (the event fit's and the posterior's), on
    the posterior's sliding continuation, whose velocity is read the same way (measured: the
    same bit for bit)."""
    import diffrax

    from granfric._exact import SolverOptions

    opts = SolverOptions(rtol=1e-8, atol=1e-10, adjoint=diffrax.ForwardMode())
    a = gf.Apparatus(**FIG2)
    tau = jnp.linspace(-0.005, 0.06, _random_threshold.DENSE_FROM + 50)

    def force(x, dense):
        p = gf.FrictionParams(alpha=x[0], b=x[1], F0=x[2], F1=1.0, n=2.0)
        F, T, _, v_min = _random_threshold._threshold_slip_force(
            p, a, x[2] + x[3], tau, opts, slide_on=True, dense=dense
        )
        return jnp.concatenate([F, T[None], v_min[None]])

    @jax.jit
    def both(x):
        return [(force(x, d), jax.jacfwd(force)(x, d)) for d in (True, False)]

    (dense, J_dense), (saved, J_saved) = both(jnp.array([146.99, 0.392, 0.44, 0.26]))
    assert np.all(np.isfinite(np.asarray(dense))) and np.all(np.isfinite(np.asarray(J_dense)))
    scale = np.max(np.abs(np.asarray(saved))), np.max(np.abs(np.asarray(J_saved)))
    assert np.max(np.abs(np.asarray(dense - saved))) <= 1e-14 * scale[0]
    assert np.max(np.abs(np.asarray(J_dense - J_saved))) <= 1e-14 * scale[1]


def test_other_parameters_match_reference():
    p, a = gf.FrictionParams(**OTHER[0]), gf.Apparatus(**OTHER[1])
    F1_i = jnp.array([0.2, 0.3, 0.45, 0.25])
    ev = gf.slips_from_thresholds(p, a, F1_i)
    refs = _reference_slips(F1_i, OTHER[0], OTHER[1])
    to_F = OTHER[1]["k"] / (OTHER[1]["M"] * 9.81)
    assert_close_pairs(
        {
            "drop": (ev.drop, np.array([r["dx_max"] - r["dx_restick"] for r in refs]) * to_F),
            "slip_duration": (ev.slip_duration, [r["slip_duration"] for r in refs]),
            "v_peak": (ev.v_peak, [r["v_max"] for r in refs]),
        },
        rtol=1e-9,
    )


def test_threshold_draws_are_truncated_normal():
    F1_i = np.asarray(gf.draw_thresholds(jax.random.key(1), 0.1, 0.1, 20000))
    assert F1_i.min() > 0
    # Normal(0.1, 0.1) truncated at 0 (α = -1): mean μ + σ φ(α)/(1 − Φ(α)) = 0.12876.
    assert abs(F1_i.mean() - 0.128760) < 4 * 0.07 / np.sqrt(F1_i.size)


def test_flags_steady_sliding_and_invalid_thresholds():
    # Fig 5(c) slides steadily: the first slip never re-sticks, nothing later happens.
    p, a = gf.FrictionParams(**PAPER), gf.Apparatus(k=1077.0, M=0.0109, V=12.4e-3)
    ev = gf.slips_from_thresholds(p, a, jnp.full(N_EVENTS, 0.22))
    assert list(ev.status_name) == ["steady-sliding"] * N_EVENTS
    assert np.all(np.isnan(ev.t_restick)) and np.isnan(ev.t_onset[1])
    ev = gf.slips_from_thresholds(
        gf.FrictionParams(**PAPER), gf.Apparatus(**FIG2), [0.2, -0.1, 0.2, 0.2]
    )
    assert list(ev.status_name) == ["ok", "invalid-input", "ok", "ok"]
    assert np.isnan(ev.drop[1]) and np.isfinite(ev.drop[0])
    assert np.all(np.isnan(ev.t_onset[2:]))  # the invalid event breaks the time line


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(F1_sd=-0.1, n_events=3), "F1_sd = -0.1"),
        (dict(F1_sd=float("nan"), n_events=3), "F1_sd = nan"),
        (dict(F1_sd=0.1, n_events=0), "n_events = 0"),
    ],
)
def test_bad_inputs_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gf.random_threshold_slips(
            gf.FrictionParams(**PAPER), gf.Apparatus(**FIG2), jax.random.key(0), **kwargs
        )


def test_drop_gradient_matches_central_differences():
    a = gf.Apparatus(**FIG2)

    def total_drop(alpha, f1):
        p = gf.FrictionParams(**{**PAPER, "alpha": alpha})
        return jnp.sum(gf.slips_from_thresholds(p, a, jnp.array([f1, 0.25, 0.2, 0.3])).drop)

    g = jax.grad(total_drop, argnums=(0, 1))(146.99, 0.2)
    h_a, h_f = 1e-3, 1e-6
    fd_a = (total_drop(146.99 + h_a, 0.2) - total_drop(146.99 - h_a, 0.2)) / (2 * h_a)
    fd_f = (total_drop(146.99, 0.2 + h_f) - total_drop(146.99, 0.2 - h_f)) / (2 * h_f)
    assert_close_pairs({"d/dalpha": (g[0], fd_a), "d/dF1_i": (g[1], fd_f)}, rtol=1e-5)


def test_cli_simulate_events_and_recording(tmp_path, capsys, fig2_events):
    import json

    import fitting
    from fitting.cli import main

    p, a, ev = fig2_events
    argv = ["simulate", "--k", "134.7", "--M", "0.0109", "--V", "113.33e-6", "--F1-sd", "0.04"]
    argv += ["--n-events", str(N_EVENTS), "--seed", "3", "--fs", "2000", "--json"]
    assert main(argv + ["--out", str(tmp_path / "rec.csv")]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = {"n", "drop_mean", "drop_sd", "recurrence_mean", "recurrence_sd"}
    assert set(out["events"]) == keys | {"slip_duration_mean", "v_peak_mean"}
    want = ev.summary()  # the same seed gives the same thresholds
    assert_close_pairs({k: (out["events"][k], want[k]) for k in keys}, rtol=1e-12)
    # The recording loads as a force_series dataset, sample for sample the model's.
    ds = fitting.load_dataset(tmp_path)
    (curve,) = ds.curves
    assert curve.kind == "force_series" and (curve.k, curve.M, curve.V) == (
        134.7,
        0.0109,
        113.33e-6,
    )
    t, F = gf.sample_recording(p, a, ev, 2000.0)
    assert_close_pairs({"t": (curve.x, t), "F": (curve.y, F)}, rtol=1e-9, atol=1e-12)
    # A second run does not overwrite the recording without --force.
    assert main(argv + ["--out", str(tmp_path / "rec.csv")]) == 2
    assert "exists" in capsys.readouterr().err
