"""The `granfric sweep`, `granfric vc` and `granfric phase-diagram` command-line contracts."""

import csv
import json

import numpy as np
import pytest

import granfric as gf
from fitting.cli import main

HEADER = "k,M,V,regime,period,amplitude,dx_max,dx_min,v_max,slip_duration,status"
# 2 k x 7 V, chunk 7: the compiled shape test_sweep uses.
SWEEP = [
    "sweep",
    "--k",
    "134.7,1077",
    "--M",
    "0.0109",
    "--V-min",
    "1e-4",
    "--V-max",
    "2e-2",
    "--n-V",
    "7",
    "--chunk-size",
    "7",
    "--no-progress",
]


def _run(capsys, argv):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_csv_columns_rows_and_empty_cells(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    code, text, _ = _run(capsys, [*SWEEP, "--out", str(out)])
    assert code == 0
    assert len(text.strip().splitlines()) == 1 and "stick-slip" in text and "14 points" in text
    lines = out.read_text().splitlines()
    assert lines[0].startswith(HEADER)
    rows = list(csv.DictReader(lines))
    assert len(rows) == 14
    assert [float(r["k"]) for r in rows] == [134.7] * 7 + [1077.0] * 7
    V = np.geomspace(1e-4, 2e-2, 7)
    np.testing.assert_allclose([float(r["V"]) for r in rows[:7]], V, rtol=1e-15)
    assert {r["status"] for r in rows} == {"ok"}
    sliding = [r for r in rows if r["regime"] == "steady-sliding"]
    slipping = [r for r in rows if r["regime"] != "steady-sliding"]
    assert sliding and slipping
    for r in sliding:
        assert r["period"] == r["amplitude"] == r["v_max"] == r["slip_duration"] == ""
        assert float(r["dx_steady"]) > 0
    # Values are the solver's, to the last digit.
    c = gf.sweep(
        gf.FrictionParams.paper(),
        gf.Apparatus(k=1077.0, M=0.0109, V=V),
        chunk_size=7,
        progress=False,
    )
    assert [r["regime"] for r in rows[7:]] == list(c.regime)
    for name in ("period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration"):
        for r, value in zip(rows[7:], np.asarray(getattr(c, name)), strict=True):
            assert (r[name] == "") == bool(np.isnan(value)), name
            if r[name]:
                assert float(r[name]) == value, name


def test_default_chunk_size_is_the_library_default():
    import inspect

    from fitting.cli import build_parser

    args = build_parser().parse_args([*SWEEP[:-3], "--out", "x.csv"])
    assert args.chunk_size == inspect.signature(gf.sweep).parameters["chunk_size"].default


def test_npz_has_an_array_per_column(tmp_path, capsys):
    out = tmp_path / "sweep.npz"
    assert _run(capsys, [*SWEEP, "--out", str(out), "--F1", "0.3"])[0] == 0
    data = np.load(out)  # no pickle needed: names are unicode arrays
    assert set(HEADER.split(",")) <= set(data.files)
    assert data["k"].shape == data["regime"].shape == (14,)
    assert data["regime"].dtype.kind == "U" and np.all(data["status"] == "ok")
    sliding = data["regime"] == "steady-sliding"
    assert np.all(np.isnan(data["period"][sliding]))
    assert np.all(np.isfinite(data["period"][~sliding]))
    # --F1 0.3 reached the solver: the rows are the F1 = 0.3 cycles, not the paper's.
    V = np.geomspace(1e-4, 2e-2, 7)
    c = gf.sweep(
        gf.FrictionParams(alpha=146.99, b=0.392, F0=0.44, F1=0.3),
        gf.Apparatus(k=1077.0, M=0.0109, V=V),
        chunk_size=7,
        progress=False,
    )
    np.testing.assert_array_equal(data["amplitude"][7:], np.asarray(c.amplitude))


def test_vc_json_matches_critical_velocity(capsys):
    code, text, _ = _run(capsys, ["vc", "--k", "1077", "--M", "0.0109", "--json"])
    assert code == 0
    out = json.loads(text)
    assert {"Vc", "k", "M", "g", "alpha", "b", "F0", "F1", "n"} <= set(out)
    assert out["k"] == 1077.0 and out["alpha"] == 146.99
    assert out["Vc"] == float(gf.critical_velocity(gf.FrictionParams.paper(), 1077.0, 0.0109))


def test_vc_readable_output_has_units(capsys):
    code, text, _ = _run(capsys, ["vc", "--k", "1077", "--M", "0.0109"])
    assert code == 0 and "mm/s" in text and "10.46" in text


def test_phase_diagram_writes_a_png_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "phase.png"
    argv = [
        "phase-diagram",
        "--k-min",
        "100",
        "--k-max",
        "1000",
        "--n-k",
        "2",
        "--V-min",
        "1e-3",
        "--V-max",
        "2e-2",
        "--n-V",
        "7",
        "--M",
        "0.0109",
        "--chunk-size",
        "7",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert _run(capsys, argv)[0] == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = out.stat().st_mtime_ns
    code, _, err = _run(capsys, argv)
    assert code == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    assert out.stat().st_mtime_ns == before


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (
            [
                "sweep",
                "--k",
                "0,1077",
                "--M",
                "0.0109",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--n-V",
                "10",
                "--out",
                "{tmp}/a.csv",
            ],
            "--k",
        ),
        (
            [
                "sweep",
                "--k",
                "1077",
                "--M",
                "0.0109",
                "--V-min",
                "1e-2",
                "--V-max",
                "1e-3",
                "--n-V",
                "10",
                "--out",
                "{tmp}/a.csv",
            ],
            "--V-min",
        ),
        (
            [
                "sweep",
                "--k",
                "1077",
                "--M",
                "0.0109",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--n-V",
                "1",
                "--out",
                "{tmp}/a.csv",
            ],
            "--n-V",
        ),
        (
            [
                "sweep",
                "--k",
                "1077",
                "--M",
                "0.0109",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--n-V",
                "10",
                "--out",
                "{tmp}/a.txt",
            ],
            "extension",
        ),
        (
            [
                "sweep",
                "--k",
                "1077",
                "--M",
                "0.0109",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--n-V",
                "10",
                "--alpha",
                "-1",
                "--out",
                "{tmp}/a.csv",
            ],
            "alpha",
        ),
        (["vc", "--k", "-5", "--M", "0.0109"], "--k"),
        (
            [
                "phase-diagram",
                "--k-min",
                "100",
                "--k-max",
                "1000",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--M",
                "0.0109",
                "--out",
                "{tmp}/p.jpg",
            ],
            "extension",
        ),
        (
            [
                "phase-diagram",
                "--k-min",
                "1000",
                "--k-max",
                "100",
                "--V-min",
                "1e-6",
                "--V-max",
                "1e-2",
                "--M",
                "0.0109",
                "--out",
                "{tmp}/p.png",
            ],
            "--k-min",
        ),
    ],
)
def test_bad_values_exit_2_with_one_line(tmp_path, capsys, argv, fragment):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, out, err = _run(capsys, argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and fragment in err
    assert not any(tmp_path.iterdir())


def test_sweep_refuses_to_overwrite_without_force(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    out.write_text("keep me\n")
    code, _, err = _run(capsys, [*SWEEP, "--out", str(out)])
    assert code == 2 and "--force" in err
    assert out.read_text() == "keep me\n"
    assert _run(capsys, [*SWEEP, "--out", str(out), "--force"])[0] == 0
    assert out.read_text().startswith(HEADER)
