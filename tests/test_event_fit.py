"""Event-conditioned fit (fitting.fit_events) on recordings it did not make.

The recordings come from tests/recordings.py, an independent scipy generator of
random-threshold stick-slip (no granfric code), with Gaussian noise and impulsive spikes.
The fit gets each event's window (onset, re-stick, onset force) from the generator's event
list, as it would from the catalogue, and must recover α, b, F0 and the distribution of the
thresholds F1_i.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import new_process
from recordings import synthetic_recording

import fitting
from fitting._event_fit import _schur_solve
from granfric._checks import status_reported_checks

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_event_fit")

RIG = dict(k=168.0, M=0.0307, V=1e-4)  # the Colas et al. rig at k = 168 N/m
TRUE = dict(alpha=98.0, b=0.73, F0=0.30, F1=0.12, F1_sd=0.02)
N_EVENTS = 40
STDERR_BOUND = {"alpha": 0.03, "b": 0.03, "F0": 0.003}  # relative, 5-7x the measured


@pytest.fixture(scope="module")
def recording():
    return synthetic_recording(
        **RIG, **TRUE, n_events=N_EVENTS, noise=1e-3, spike_rate=0.002, spike_size=0.02, seed=7
    )


@pytest.fixture(scope="module")
def result(recording):
    rec = dict(t=recording["t"], F=recording["F"], **RIG)
    return fitting.fit_events([rec], [recording["events"]])


def test_recovers_the_friction_law(result):
    assert result.converged, result.message
    assert result.n_events == N_EVENTS and not result.skipped
    for name in ("alpha", "b", "F0"):
        err = result.stderr[name]
        assert result.identifiable[name] and err is not None
        # Measured on this recording (seed 7): errors 0.31, 0.13, 0.31 stderr (α, b, F0);
        # up to 2.5 stderr on other seeds. stderr 0.6 % (α), 0.6 % (b), 0.04 % (F0).
        assert abs(result.params[name] - TRUE[name]) < 3 * err, (name, result.params[name], err)
        assert err < STDERR_BOUND[name] * TRUE[name], (name, err)


def test_recovers_the_threshold_distribution(result, recording):
    th = result.threshold
    drawn = np.asarray(recording["F1"])
    # The fitted F1_i against the drawn ones (noise 1e-3 Mg). Measured: max |error| 2.3e-4,
    # mean 2.6e-5, sd 1.2e-6 Mg.
    fitted = np.array([e["F1_i"] for e in result.events])
    assert np.max(np.abs(fitted - drawn)) < 2e-3
    assert abs(th["F1_mean"] - drawn.mean()) < 2.6e-4
    assert abs(th["F1_sd"] - drawn.std(ddof=1)) < 1.2e-5
    # The standard errors are the sampling errors of 40 draws.
    assert math.isclose(th["F1_mean_stderr"], th["F1_sd_raw"] / math.sqrt(N_EVENTS))


def test_json_has_the_documented_keys(result):
    out = result.as_json()
    for key in ("params", "stderr", "identifiable", "correlation", "converged", "curves"):
        assert key in out
    assert set(out["threshold"]) >= {"F1_mean", "F1_sd"} and out["n_events"] == N_EVENTS
    json.dumps(out, allow_nan=False)
    # Residuals at the noise level: the noise sd is 1e-3 Mg, spikes add a little.
    assert 1e-3 < out["curves"][0]["rms"] < 2e-3


def test_garbage_is_never_converged(recording):
    F = np.where(np.arange(recording["t"].size) % 2, 1e300, -1e300)
    with pytest.raises(ValueError, match="is absurd"):
        fitting.fit_events([dict(t=recording["t"], F=F, **RIG)], [recording["events"]])
    # A drive 1000 times too fast: the model slides steadily, no slip can re-stick.
    fast = dict(t=recording["t"], F=recording["F"], **{**RIG, "V": 0.1})
    res = fitting.fit_events([fast], [recording["events"][:N_EVENTS]], max_steps=3)
    assert not res.converged and "did not re-stick" in res.message
    json.dumps(res.as_json(), allow_nan=False)


def test_bad_recordings_raise_clear_errors(recording):
    t, F = recording["t"].copy(), recording["F"].copy()
    F[10] = math.nan
    with pytest.raises(ValueError, match="finite"):
        fitting.fit_events([dict(t=t, F=F, **RIG)], [recording["events"]])
    with pytest.raises(ValueError, match="increase strictly"):
        fitting.fit_events([dict(t=t[::-1], F=recording["F"], **RIG)], [recording["events"]])
    with pytest.raises(ValueError, match="V = -1"):
        fitting.fit_events([dict(t=t, F=recording["F"], **{**RIG, "V": -1})], [[]])
    with pytest.raises(ValueError, match="no usable slip event"):
        fitting.fit_events([dict(t=t, F=recording["F"], **RIG)], [[]])


def test_runs_by_recording_and_one_after_another_equal_one_vmapped_run(recording, result):
    """The event model lays its slips out three ways: every slip one after another
    (``lax.map``; the fit's layout for several recordings on CPU), one vmapped run per
    recording with its windows cut to the recording's longest, the runs one after another
    (the posterior's layout on CPU, ``EventProblem._groups``), and one vmapped run of every
    slip (one recording; other backends). The fixture's recording given as two recordings
    of 20 slips, its windows padded 64 samples past the longest (so both runs are cut): at
    the fitted θ all three give the same residuals, Jacobian blocks, model force and slip
    durations up to rounding, 0 in the cut padding, and flag the same events (measured,
    relative to each quantity's largest value: the runs within 7.9e-16 of one vmapped run;
    one after another r 1.5e-13, J_shared 1.9e-13, J_event 1.7e-12, F 7.2e-15, slip
    durations 5.1e-15, the adaptive solves' rounding differing)."""
    tol_mapped = dict(r=1e-12, Jg=1e-12, Je=1e-11, F=5e-14, T=5e-14)
    rec = dict(t=recording["t"], F=recording["F"], **RIG)
    ev = recording["events"]
    halves = [ev[:20], ev[20:]]  # one dict per slip
    longest = fitting.EventProblem([rec], [ev]).K
    problem = fitting.EventProblem([rec, rec], halves, pad_to=longest + 64)
    E, K = problem.n_events, problem.K
    runs = problem._groups
    assert [run[:2] for run in runs] == [(0, 20), (20, 40)] and all(w < K for *_, w in runs)
    with status_reported_checks():
        outs = [
            problem._call(problem._args, result.theta, math.inf, problem.tau, **kw)
            for kw in (
                dict(groups=runs, vmap_events=True),
                {},
                dict(groups=((0, E, K),), vmap_events=True),
            )
        ]
    runs_vmapped, one_by_one, one_run = ([np.asarray(x) for x in out] for out in outs)
    assert not problem._fit_vmapped  # {}: the fit's layout, one after another
    r, Jg, Je, ok, F, T = one_run
    assert ok.all() and np.isfinite(T).all() and Je.shape == (E, K, 2)
    assert not np.any(r[~problem.mask]) and not np.any(Je[~problem.mask])
    for other, tol in ((runs_vmapped, dict.fromkeys(tol_mapped, 5e-15)), (one_by_one, tol_mapped)):
        for name, a, b in zip(("r", "Jg", "Je", "ok", "F", "T"), other, one_run, strict=True):
            if a.dtype == bool:
                np.testing.assert_array_equal(a, b, err_msg=name)
            else:
                assert np.max(np.abs(a - b)) <= tol[name] * np.max(np.abs(b)), name


def test_schur_step_equals_the_dense_solve():
    rng = np.random.default_rng(0)
    E, nf, K = 7, 3, 11
    Jg, Je, r = rng.normal(size=(E, K, nf)), rng.normal(size=(E, K, 2)), rng.normal(size=(E, K))
    mu = 0.1
    # Dense Jacobian of the block-arrow problem: shared columns, then 2 per event.
    J = np.zeros((E * K, nf + 2 * E))
    for e in range(E):
        J[e * K : (e + 1) * K, :nf] = Jg[e]
        J[e * K : (e + 1) * K, nf + 2 * e : nf + 2 * e + 2] = Je[e]
    H = J.T @ J
    d = np.diag(H)
    want = np.linalg.solve(H + mu * np.diag(d), -J.T @ r.ravel())
    Hgg = np.einsum("ekp,ekq->pq", Jg, Jg)
    Hge = np.einsum("ekp,ekq->epq", Jg, Je)
    Hee = np.einsum("ekp,ekq->epq", Je, Je)
    dg, de = _schur_solve(
        Hgg,
        Hge,
        Hee,
        np.einsum("ekp,ek->p", Jg, r),
        np.einsum("ekp,ek->ep", Je, r),
        mu,
        d[:nf],
        d[nf:].reshape(E, 2),
    )
    np.testing.assert_allclose(np.concatenate([dg, de.ravel()]), want, rtol=1e-10, atol=1e-12)


def test_the_jacobian_at_the_start_matches_central_differences_on_a_real_slip():
    """The event model's Jacobian blocks at the fit's start, on a catalogued slip of a real
    recording (k168_V1100 of data/colas2019), against central differences in every
    parameter. The catalogue puts the onset on a sample, and the start's onset shift is 0:
    that sample's time derivative used to be halved there (``jnp.clip``'s derivative is
    split at a tie; granfric/_random_threshold.py), half the difference quotient."""
    ds = fitting.load_dataset(Path(__file__).resolve().parents[1] / "data" / "colas2019")
    recs, evs, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=1)
    problem = fitting.EventProblem(recs, evs)
    theta = np.asarray(problem.theta0, float)
    r, J_shared, J_event, ok, _, _ = problem.evaluate(theta)
    assert ok.all() and np.any(np.where(problem.mask, problem.tau, np.nan) == 0.0)
    J = np.concatenate([J_shared[0], J_event[0]], axis=1)  # one slip: (samples, parameters)
    assert J.shape[1] == theta.size
    worst = 0.0
    for j in range(theta.size):
        step = np.zeros_like(theta)
        step[j] = 1e-6 * max(1.0, abs(theta[j]))
        fd = (problem.evaluate(theta + step)[0] - problem.evaluate(theta - step)[0])[0]
        fd = fd / (2 * step[j])
        worst = max(worst, np.max(np.abs(J[:, j] - fd)) / np.max(np.abs(fd)))
    # measured: 7.9e-8 of a column's largest entry (without the fix 0.21, the halved entry)
    assert worst < 5e-7, worst


def test_cli_fit_events_on_catalogued_creeping_recording(tmp_path, capsys):
    """The whole path a user takes: a recording in a dataset, catalogued, then fitted; here
    with a little creep before each slip (5 % of V at the onset), which the model lacks."""
    from fitting.cli import main

    recording = synthetic_recording(
        **RIG,
        **TRUE,
        n_events=N_EVENTS,
        noise=1e-3,
        spike_rate=0.002,
        spike_size=0.02,
        creep=0.05,
        seed=7,
    )
    data = tmp_path / "data"
    data.mkdir()
    table = np.column_stack([recording["t"], recording["F"]])
    np.savetxt(data / "rec.csv", table, delimiter=",", header="t_s,F_over_Mg", comments="")
    (data / "dataset.toml").write_text(
        'title = "synthetic"\nreference = "tests/recordings.py"\n\n[[curves]]\n'
        'file = "rec.csv"\nkind = "force_series"\nx_unit = "s"\ny_unit = "1"\n'
        f"k = {RIG['k']}\nM = {RIG['M']}\nV = {RIG['V']}\n"
    )
    out_dir = tmp_path / "fit"
    assert main(["fit", str(data), "--events", "--json", "--quiet", "--out", str(out_dir)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["converged"], out["message"]
    # The catalogue finds every event but may flag the first (no full ramp before it).
    assert N_EVENTS - 2 <= out["n_events"] <= N_EVENTS
    # Measured (catalogued windows, whose onsets come 5-7 ms after the true ones; the onset
    # shifts absorb that): errors +1.52, +1.27, -0.97 stderr (α, b, F0); threshold mean and
    # sd 1.1e-4 and -2.6e-5 Mg off those of the drawn F1_i. (Without creep: -0.80, -0.21,
    # -0.00 stderr; 1.3e-5 and 7e-7 Mg.)
    for name in ("alpha", "b", "F0"):
        assert abs(out["params"][name] - TRUE[name]) < 3 * out["stderr"][name], name
    drawn = np.asarray(recording["F1"])
    assert abs(out["threshold"]["F1_mean"] - drawn.mean()) < 1e-3
    assert abs(out["threshold"]["F1_sd"] - drawn.std(ddof=1)) < 2.5e-4
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "event_fit.png",
        "provenance.json",
        "report.json",
    ]
    # F1 is per event: freeing it is refused in one line.
    assert main(["fit", str(data), "--events", "--free", "alpha,F1"]) == 2
    assert "F1 is per event" in capsys.readouterr().err


@pytest.mark.parametrize("failure", ["raises", "non-finite"])
def test_a_trial_step_the_solver_refuses_is_rejected(recording, result, monkeypatch, failure):
    # Seen on k2254_V42 of data/colas2019: a runtime check inside the slip solver raised at
    # an LM trial point and ended the fit. Such a trial must count as an uphill step, whether
    # the solver raises or (its checks traced off) returns non-finite values.
    from fitting._event_fit import _lm

    rec = dict(t=recording["t"], F=recording["F"], **RIG)
    problem = fitting.EventProblem([rec], [recording["events"]])  # shapes of `result`'s
    blocks = problem.blocks

    def refuse(theta, scale=math.inf):
        out = blocks(theta, scale)
        if np.array_equal(theta, problem.theta0):
            return out
        if failure == "raises":
            raise ValueError("a linear solver received non-finite input")
        return (np.full_like(out[0], np.nan), *out[1:])

    monkeypatch.setattr(problem, "blocks", refuse)
    theta, converged, steps = _lm(problem, problem.theta0, math.inf, 4, None)
    assert steps == 4 and not converged
    assert np.array_equal(theta, problem.theta0)


def test_a_process_loads_the_stored_event_model_which_is_the_traced_one(
    recording, result, monkeypatch
):
    """With the compilation cache on (as in this session, conftest.py), the event model's
    trace is kept beside it (``fitting._event_fit._model_program``, written by the fixture's
    fit): a process that has not loaded it yet (its loaded programs cleared here) evaluates
    the fixture's problem without tracing the slip model or exporting anything, and the
    stored program gives what ``_evaluate`` traced afresh gives (the cache off), bit for
    bit: the same program, compiled by the same XLA."""
    import jax

    import fitting._event_fit as event_fit
    from granfric import _cache

    def traced(*args, **kwargs):
        raise AssertionError("traced again although the model's trace is stored")

    assert _cache.active_cache_dir() is not None
    rec = dict(t=recording["t"], F=recording["F"], **RIG)
    new_process(monkeypatch)
    monkeypatch.setattr(event_fit, "_threshold_slip_force", traced)
    monkeypatch.setattr(jax.export, "export", traced)
    problem = fitting.EventProblem([rec], [recording["events"]])
    loaded = problem.evaluate(result.theta)
    monkeypatch.undo()
    monkeypatch.setattr(_cache, "_active_dir", None)
    plain = problem.evaluate(result.theta)
    assert loaded[3].all()
    for name, a, b in zip(("r", "J_shared", "J_event", "ok", "F", "T"), loaded, plain, strict=True):
        np.testing.assert_array_equal(a, b, err_msg=name)
