"""The `granfric simulate` command-line contract."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from reference import reference_trajectory

import granfric as gf
from fitting.cli import main

FIG2 = ["--k", "134.7", "--M", "0.0109", "--V", "113.33e-6"]
KEYS = ("regime", "period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration")


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_json_has_the_contract_keys_and_matches_the_solver(capsys):
    out = _json(capsys, ["simulate", *FIG2, "--json"])
    assert set(KEYS) <= set(out)
    assert out["inputs"]["k"] == 134.7 and out["inputs"]["method"] == "exact"
    c = gf.stick_slip_cycle(gf.FrictionParams.paper(), gf.Apparatus.paper_fig2())
    assert out["regime"] == "stick-slip"
    assert out["period"] == pytest.approx(float(c.period), rel=1e-12)
    assert out["amplitude"] == pytest.approx(float(c.amplitude), rel=1e-12)


def test_steady_sliding_reports_null_observables(capsys):
    out = _json(capsys, ["simulate", "--k", "1077", "--M", "0.0109", "--V", "12.4e-3", "--json"])
    assert out["regime"] == "steady-sliding"
    assert all(out[key] is None for key in KEYS if key != "regime")


def test_smooth_method_agrees_with_exact(capsys):
    exact = _json(capsys, ["simulate", *FIG2, "--json"])
    smooth = _json(capsys, ["simulate", *FIG2, "--json", "--method", "smooth"])
    assert smooth["period"] == pytest.approx(exact["period"], rel=2e-3)
    assert smooth["amplitude"] == pytest.approx(exact["amplitude"], rel=2e-3)


def test_parameter_flags_are_used(capsys):
    base = _json(capsys, ["simulate", *FIG2, "--json"])
    other = _json(capsys, ["simulate", *FIG2, "--json", "--F1", "0.3", "--alpha", "100"])
    assert other["inputs"]["F1"] == 0.3 and other["inputs"]["alpha"] == 100.0
    assert other["amplitude"] > base["amplitude"]


def test_readable_summary_has_units(capsys):
    assert main(["simulate", *FIG2]) == 0
    text = capsys.readouterr().out
    for fragment in ("stick-slip", " s\n", " um", " mm/s", " ms"):
        assert fragment in text


def test_trajectory_csv(tmp_path, capsys):
    path = tmp_path / "traj.csv"
    assert main(["simulate", *FIG2, "--out", str(path), "--t-end", "6", "--samples", "301"]) == 0
    with open(path) as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t", "x", "v", "dx", "F"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (301, 5)
    t = data[:, 0]
    assert t[-1] == 6.0
    # Every column against the independent reference trajectory (written to 11 digits; the
    # solver matches the reference to ~1e-8 of each variable's scale).
    want = reference_trajectory(
        alpha=146.99, b=0.392, F0=0.44, F1=0.22, n=2.0, k=134.7, M=0.0109, V=113.33e-6, t=t
    )
    for j, name in enumerate(("x", "v", "dx", "F"), start=1):
        scale = np.max(np.abs(want[name]))
        np.testing.assert_allclose(data[:, j], want[name], atol=1e-7 * scale, err_msg=name)
    assert np.any(want["v"] > 0) and np.any(want["v"] == 0)
    # An existing file is never replaced without --force.
    before = path.read_bytes()
    assert main(["simulate", *FIG2, "--out", str(path)]) == 2
    assert "exists" in capsys.readouterr().err
    assert path.read_bytes() == before
    assert main(["simulate", *FIG2, "--out", str(path), "--samples", "11", "--force"]) == 0
    assert len(path.read_text().splitlines()) == 12


@pytest.mark.parametrize(
    "argv,fragment",
    [
        (["simulate", "--k", "-1", "--M", "0.0109", "--V", "1e-4"], "Apparatus.k = -1.0 N/m"),
        (["simulate", "--k", "abc", "--M", "0.0109", "--V", "1e-4"], "expected a number"),
        (["simulate", "--k", "1", "--M", "0.0109"], "--V"),
        (["simulate", *FIG2, "--alpha", "0"], "FrictionParams.alpha = 0.0"),
        (["simulate", *FIG2, "--b", "nan"], "finite"),
        (["simulate", *FIG2, "--method", "rk4"], "invalid choice"),
        (["simulate", *FIG2, "--t-end", "-2"], "--t-end"),
        (["simulate", *FIG2, "--bogus"], "unrecognized"),
    ],
)
def test_bad_input_is_one_line_and_status_2(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert fragment in err


def test_console_script_exits_2_without_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "fitting.cli", "simulate", "--k", "0", "--M", "1", "--V", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
