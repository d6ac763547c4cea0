"""Identifiability, robust loss and the ``granfric fit`` command line.

One slip-velocity dataset (made by tests/reference.py) serves all fits here: slip
velocities do not depend on F0 at all (with u = k δx − F0 M g the slip equations hold F0
nowhere), so F0 must be reported not identifiable while α, b and F1 are.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_fit_recovery import TRUE, _slip_velocity, _write

import fitting
from fitting import FitProblem, fit, gauss_newton
from fitting.cli import main


@pytest.fixture(scope="module")
def slip_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("slip")
    rng = np.random.default_rng(3)
    curves = []
    for V in (5e-5, 3e-4):
        tau, v, sigma = _slip_velocity(rng, 134.7, V, num=100)
        curves.append(
            (
                f"slip_{V:g}.csv",
                "slip_velocity",
                tau,
                v,
                dict(x_unit="s", y_unit="m/s", k=134.7, M=0.0109, V=V, sigma=sigma),
            )
        )
    _write(path, curves)
    return path


def test_cli_json_and_f0_not_identifiable(slip_dir, tmp_path, capsys):
    out = tmp_path / "result"
    code = main(
        [
            "fit",
            str(slip_dir),
            "--json",
            "--quiet",
            "--init",
            "alpha=100,b=0.5,F1=0.28",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    for key in (
        "params",
        "stderr",
        "identifiable",
        "correlation",
        "loss",
        "converged",
        "n_points",
        "curves",
    ):
        assert key in report
    assert set(report["params"]) == {"alpha", "b", "F0", "F1"}
    assert report["identifiable"]["F0"] is False and report["stderr"]["F0"] is None
    for name in ("alpha", "b", "F1"):
        assert report["identifiable"][name] is True
        assert report["stderr"][name] > 0
        assert abs(report["params"][name] - TRUE[name]) <= 0.03 * TRUE[name]
    assert report["n_points"] == 200
    assert {c["kind"] for c in report["curves"]} == {"slip_velocity"}
    for c in report["curves"]:
        assert set(c) >= {"file", "kind", "n", "rms_weighted", "rms"}
    files = {p.name for p in out.iterdir()}
    assert {"report.json", "provenance.json"} <= files
    assert sum(name.endswith(".png") for name in files) == 2
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["dataset_hash"] == fitting.dataset_hash(slip_dir)
    # An existing, non-empty result directory is refused without --force (exit 2, one line).
    code = main(["fit", str(slip_dir), "--json", "--quiet", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "--force" in err and len(err.splitlines()) == 1


def test_cli_smooth_method_recovers_the_reference_parameters(slip_dir, capsys):
    """--method smooth fits the smoothed ODE to the same reference data: α, b, F1 within 3 %
    of the values the data were made with, as the exact fit above."""
    argv = ["fit", str(slip_dir), "--json", "--quiet", "--method", "smooth"]
    assert main([*argv, "--init", "alpha=100,b=0.5,F1=0.28"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["converged"] is True
    for name in ("alpha", "b", "F1"):
        assert abs(report["params"][name] - TRUE[name]) <= 0.03 * TRUE[name], name


@pytest.mark.parametrize(
    "flags",
    [
        ["--free", "alpha,bogus"],
        ["--free", "alpha,alpha"],
        ["--init", "alpha=abc"],
        ["--init", "alpha=-3"],
        ["--init", "gamma=1"],
        ["--method", "rk4"],
        ["--starts", "0"],
        ["--loss", "cauchy"],
    ],
)
def test_cli_bad_flags_exit_2(slip_dir, flags, capsys):
    assert main(["fit", str(slip_dir), *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err


def test_cli_dataset_error_exit_2(tmp_path, capsys):
    (tmp_path / "dataset.toml").write_text('title = "x"\n')
    assert main(["fit", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "reference" in err


def test_huber_resists_spikes(slip_dir):
    ds = fitting.load_dataset(slip_dir)
    # Inject impulsive spikes (+30 sigma on 5 % of the points of each curve).
    rng = np.random.default_rng(11)
    curves = []
    for c in ds.curves:
        y = c.y.copy()
        idx = rng.choice(y.size, size=5, replace=False)
        y[idx] += 30 * c.sigma
        curves.append(fitting.Curve(**{**c.__dict__, "y": y}))
    spiky = type(ds)(**{**ds.__dict__, "curves": tuple(curves)})
    free = ("alpha", "b", "F1")
    problem = FitProblem(spiky, free)
    robust = fit(spiky, free, loss="huber", problem=problem)
    plain = fit(spiky, free, loss="l2", problem=problem)
    err_robust = max(abs(robust.params[n] / TRUE[n] - 1) for n in free)
    err_plain = max(abs(plain.params[n] / TRUE[n] - 1) for n in free)
    assert err_robust < 0.03, robust.params
    assert err_robust < 0.5 * err_plain, (robust.params, plain.params)


def test_gauss_newton_matches_linear_regression():
    # y = c0 + c1 x with known sigma: the covariance is exactly (X^T W X)^-1.
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 50)
    sigma = 0.1
    X = np.column_stack([np.ones_like(x), x]) / sigma
    r = rng.standard_normal(x.size)
    out = gauss_newton(X, r, ["c0", "c1"], [1.0, 1.0], 2, sigma_known=True)
    cov = np.linalg.inv(X.T @ X)
    assert np.allclose(out["stderr"]["c0"], np.sqrt(cov[0, 0]), rtol=1e-10)
    assert np.allclose(out["stderr"]["c1"], np.sqrt(cov[1, 1]), rtol=1e-10)
    assert np.isclose(out["correlation"]["c0"]["c1"], cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]))
    # Monte Carlo: the scatter of least-squares estimates matches the stderr.
    truth = np.array([0.3, -1.2])
    fits = []
    for _ in range(2000):
        y = X @ truth + rng.standard_normal(x.size)
        fits.append(np.linalg.lstsq(X, y, rcond=None)[0])
    scatter = np.std(fits, axis=0)
    assert np.allclose(scatter, np.sqrt(np.diag(cov)), rtol=0.1)


def test_gauss_newton_flags_null_direction():
    # Third column duplicates the second: only their difference... neither is determined.
    rng = np.random.default_rng(1)
    A = rng.standard_normal((40, 2))
    J = np.column_stack([A, A[:, 1], np.zeros(40)])
    out = gauss_newton(
        J, rng.standard_normal(40), ["a", "b", "c", "d"], [1, 1, 1, 1], 4, sigma_known=True
    )
    assert out["identifiable"] == {"a": True, "b": False, "c": False, "d": False}
    assert out["stderr"]["b"] is None and out["stderr"]["d"] is None
    assert out["stderr"]["a"] > 0


def _force_series_dir(path, t, F):
    path.mkdir()
    rows = "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(t, F, strict=True))
    (path / "rec.csv").write_text("t_s,F_over_Mg\n" + rows + "\n")
    (path / "dataset.toml").write_text(
        'title = "x"\nreference = "x"\n[[curves]]\nfile = "rec.csv"\nkind = "force_series"\n'
        'x_unit = "s"\ny_unit = "1"\nk = 168\nM = 0.0307\nV = 1e-4\n'
    )
    return path


@pytest.mark.parametrize("events", [False, True])
def test_cli_absurd_force_series_is_refused(tmp_path, capsys, events):
    # Issue 8: a curve of ±1e300 used to give "converged True" with rms inf.
    t = np.arange(200) / 2000.0
    F = np.where(np.arange(200) % 2 == 1, 1e300, -1e300)
    path = _force_series_dir(tmp_path / "absurd", t, F)
    assert main(["fit", str(path), *(["--events"] if events else [])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "absurd" in err and "1e+300" in err


@pytest.mark.parametrize(
    "kind, needle",
    [("flat", "no slip event"), ("nan", "non-finite"), ("nan-row", "gap")],
)
def test_cli_events_bad_recording_one_line_error(tmp_path, capsys, kind, needle):
    t = np.arange(4000) / 2000.0
    F = np.full(t.size, 0.3)
    if kind == "nan":
        F[1000:1010] = np.nan
    if kind == "nan-row":  # a gap in the timestamps
        t, F = np.delete(t, np.arange(1000, 1200)), np.delete(F, np.arange(1000, 1200))
    path = _force_series_dir(tmp_path / kind, t, F)
    assert main(["fit", str(path), "--events", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err.lower(), err


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--max-events", "5"], "--max-events needs --events"),
        (["--curve", "rec.csv"], "--curve needs --events"),
        (["--events", "--max-events", "0"], "expected >= 1"),
        (["--events", "--curve", "other.csv"], "no curve 'other.csv'"),
    ],
)
def test_cli_event_selection_flags(tmp_path, capsys, flags, needle):
    t = np.arange(400) / 2000.0
    path = _force_series_dir(tmp_path / "rec", t, 0.3 + 0.01 * np.sin(40 * t))
    assert main(["fit", str(path), "--quiet", *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_select_events_is_seeded_and_in_time_order():
    from fitting._event_fit import select_events

    a, b = select_events(100, 10, 3, 1), select_events(100, 10, 3, 1)
    assert np.array_equal(a, b) and a.size == 10 and np.all(np.diff(a) > 0)
    assert not np.array_equal(a, select_events(100, 10, 3, 2))  # each recording its own draw
    assert np.array_equal(select_events(7, 10, 3, 1), np.arange(7))
