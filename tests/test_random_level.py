"""Per-event dynamic levels (``random_F0``): each slip slides against its own F0_i.

Truth: recordings from the independent generator (tests/recordings.py, scipy only) with
F0_i ~ Normal(F0, F0_sd) drawn per event. Checks: the event fit with ``random_F0`` recovers
α, b and every F0_i and F1_i, and reports the levels' spread; one shared F0 cannot follow
such a recording (its residuals are many times the noise); the posterior's intervals hold
the levels' and thresholds' mean and spread, and its α and b agree with the fit.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers import assert_failed_diagnostics_are_warned
from recordings import synthetic_recording

import fitting

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_random_level")

RIG = dict(k=168.0, M=0.0307, V=1e-4)
TRUE = dict(alpha=98.0, b=0.73, F0=0.30, F1=0.12, F1_sd=0.02, F0_sd=0.02)
NOISE = 1e-3


@pytest.fixture(scope="module")
def recording():
    rec = synthetic_recording(**RIG, **TRUE, n_events=8, noise=NOISE, seed=11)
    return rec, [dict(t=rec["t"], F=rec["F"], **RIG)], [rec["events"]]


@pytest.fixture(scope="module")
def fits(recording):
    _, recs, evs = recording
    problem = fitting.EventProblem(recs, evs, random_F0=True)
    levels = fitting.fit_events(recs, evs, problem=problem)
    shared = fitting.fit_events(
        recs, evs, problem=fitting.EventProblem(recs, evs, pad_to=problem.K)
    )
    return problem, levels, shared


def test_fit_recovers_the_law_and_every_level(recording, fits):
    rec, _, _ = recording
    _, fit, _ = fits
    assert fit.converged, fit.message
    assert fit.free == ("alpha", "b")
    for name in ("alpha", "b"):
        # within 3 standard errors (noise 1e-3 M g on 8 slips)
        assert abs(fit.params[name] - TRUE[name]) < 3 * fit.stderr[name], name
    F0_i = np.array([e["F0_i"] for e in fit.events])
    F1_i = np.array([e["F1_i"] for e in fit.events])
    # F_onset = F0_i + F1_i is pinned by the recorded onset force, the split between level
    # and threshold only through the slip's size and damping: errors of F0_i and F1_i are
    # opposite and common to all events (they go with b's error). Measured on this
    # recording: every F0_i 1.6e-3 to 2.3e-3 too high, F1_i as much too low, b 2.2
    # standard errors low. Each event's deviation from the mean level is sharper (to 4e-4).
    assert np.max(np.abs(F0_i - rec["F0"])) < 5e-3
    assert np.max(np.abs(F1_i - rec["F1"])) < 5e-3
    assert np.max(np.abs(F0_i + F1_i - rec["F0"] - rec["F1"])) < 5e-4
    dev, dev_true = F0_i - F0_i.mean(), rec["F0"] - rec["F0"].mean()
    assert np.max(np.abs(dev - dev_true)) < 1e-3
    level = fit.level
    assert level["F0_mean"] == pytest.approx(np.mean(rec["F0"]), abs=5e-3)
    assert level["F0_sd"] == pytest.approx(np.std(rec["F0"], ddof=1), abs=1e-3)
    assert fit.params["F0"] == level["F0_mean"]
    js = fit.as_json()
    assert js["level"]["F0_sd"] == level["F0_sd"] and "F0" not in js["fixed"]
    assert js["settings"]["random_F0"] is True


def test_one_shared_level_cannot_follow_varying_levels(fits):
    _, levels, shared = fits
    rms_levels = levels.curves[0]["rms_weighted"]
    rms_shared = shared.curves[0]["rms_weighted"]
    # with its own level per slip the residuals are the noise (weighted rms ~ 1); one F0
    # for all misses each slip by its level's deviation, ~0.02 M g = 20 noise sd
    assert rms_levels < 1.3
    assert rms_shared > 5 * rms_levels, (rms_shared, rms_levels)


def test_random_F0_needs_another_free_parameter(recording):
    _, recs, evs = recording
    with pytest.raises(ValueError, match="other than F0"):
        fitting.EventProblem(recs, evs, free=("F0",), random_F0=True)


def test_posterior_intervals_hold_the_truth(recording, fits):
    rec, recs, evs = recording
    problem, fit, _ = fits
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        post = fitting.sample_event_posterior(
            recs, evs, problem=problem, fit_result=fit, chains=2, warmup=150, samples=150
        )
    s = post.summary
    messages = [str(w.message) for w in caught]
    assert set(s["mean"]) == {"alpha", "b", "F1", "F1_sd", "F0", "F0_sd", "noise_scale"}
    # Divergent draws and R-hat of two chains of 150 draws vary with the chains drawn, i.e.
    # with the seed and with any change of rounding (another CPU, another release). Seeds
    # 0-7, chains from the posterior mode at acceptance 0.95: no divergent draw, largest
    # R-hat 1.005-1.048. Before, from the least-squares optimum at 0.8: 0 0 0 0 1 0 0 0
    # divergent draws of 300 at the sampler's tolerances (1e-8), R-hat 1.011-1.051; at
    # 1e-10, 0 0 0 0 0 5 0 2 and 1.020-1.056; on another CPU, 3 of seeds 0-9 had 1-3 at
    # 1e-10 and one an R-hat of 1.061. Everything else asserted here held in every one of
    # those runs. What holds in every run: few divergent draws, chains that broadly agree,
    # and either said in a warning.
    assert s["divergences"] <= 0.02 * s["draws"], messages
    names = ("alpha", "b", "F1", "F1_sd", "F0", "F0_sd")
    for name in names:
        assert s["rhat"][name] < 1.1, (name, s["rhat"][name])
    assert_failed_diagnostics_are_warned(s, messages, names, 2)
    for name in ("F1", "F1_sd", "F0", "F0_sd"):
        lo, hi = s["hdi_95"][name]
        assert lo < TRUE[name] < hi, (name, lo, hi)
    # This recording's least-squares b is 2.2 standard errors from the truth (the fit's test
    # above): a property of the data, so a correct posterior puts the truth outside its 95 %
    # HDI about as often as inside. What must hold instead: α and b agree with the fit
    # (centre and spread) and hold the truth within 3 posterior sd. Measured over seeds 0-7:
    # means within 0.20 standard errors of the fit's, sd / stderr 0.91-1.08, b's truth
    # 1.9-2.4 sd away (before, from the least-squares optimum: 0.14, 0.94-1.09, 1.9-2.2;
    # at 1e-10: 0.14, 0.96-1.26, 1.8-2.3).
    for name in ("alpha", "b"):
        mean, sd = s["mean"][name], s["sd"][name]
        assert abs(mean - TRUE[name]) < 3 * sd, (name, mean, sd)
        assert abs(mean - fit.params[name]) < 0.5 * fit.stderr[name], (name, mean)
        assert 0.75 < sd / fit.stderr[name] < 1.33, (name, sd / fit.stderr[name])
    assert 0.8 < s["mean"]["noise_scale"] < 1.25
    F0_i = np.asarray(post.idata.posterior["F0_i"]).reshape(-1, 8).mean(0)
    assert np.max(np.abs(F0_i - rec["F0"])) < 5e-3  # see the fit's test: a common shift
    assert post.idata.posterior["F0_i"].shape == (2, 150, 8)
