"""`granfric data import-wpd` and `granfric data make-synthetic` from the command line, and
the atomic writer's failure path."""

from __future__ import annotations

import io
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

import granfric._io as io_mod
from fitting import load_dataset
from fitting.cli import main
from granfric._io import OutputExistsError, atomic_write_text

DATA = Path(__file__).resolve().parents[1] / "data"
WPD = "0.1,2.5\n0.4,7.25\n0.9,3\n1.6,0.5\n"


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.suffix != ".md"}


def _assert_same_manifest(got: bytes, want: bytes) -> None:
    """Same text but for floats (sigma comes from the data), which agree to 1e-8."""
    got, want = (tomllib.loads(text.decode()) for text in (got, want))

    def compare(a, b, where):
        assert type(a) is type(b), where
        if isinstance(a, dict):
            assert a.keys() == b.keys(), where
            for key in a:
                compare(a[key], b[key], f"{where}.{key}")
        elif isinstance(a, list):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                compare(x, y, f"{where}[{i}]")
        elif isinstance(a, float):
            assert a == pytest.approx(b, rel=1e-8), where
        else:
            assert a == b, where

    compare(got, want, "dataset.toml")


def test_make_synthetic_reproduces_data_synthetic(tmp_path, capsys):
    out = tmp_path / "synthetic"
    assert main(["data", "make-synthetic", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    shipped, made = _files(DATA / "synthetic"), _files(out)
    assert shipped and set(made) == set(shipped)
    _assert_same_manifest(made["dataset.toml"], shipped["dataset.toml"])
    # The values to the solver's accuracy: adaptive steps turn any change of rounding into
    # ~1e-10 relative changes, i.e. the last of the 10 digits written.
    for name in sorted(set(made) - {"dataset.toml"}):
        got, want = (
            np.loadtxt(io.BytesIO(f[name]), delimiter=",", skiprows=1) for f in (made, shipped)
        )
        assert got.shape == want.shape, name
        for j in range(want.shape[1]):  # 9e-10 of each column's scale measured
            atol = 1e-8 * float(np.max(np.abs(want[:, j])))
            np.testing.assert_allclose(got[:, j], want[:, j], rtol=0, atol=atol, err_msg=name)
    # ... and it refuses to overwrite them without --force: one line, exit 2.
    before = _files(out)
    assert main(["data", "make-synthetic", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pass --force" in err
    assert _files(out) == before


def test_import_wpd_from_the_command_line(tmp_path, capsys):
    export = tmp_path / "Default Dataset.csv"
    export.write_text(WPD)
    into = tmp_path / "mine"
    argv = [
        "data", "import-wpd", str(export), "--into", str(into), "--kind", "slip_velocity",
        "--x-unit", "ms", "--y-unit", "mm/s", "--k", "135", "--M", "0.0109",
        "--V", "113.33e-6", "--sigma", "0.1", "--name", "slip.csv",
    ]  # fmt: skip
    assert main(argv) == 0
    assert "slip.csv" in capsys.readouterr().out
    assert (into / "slip.csv").read_text() == WPD
    (curve,) = load_dataset(into).curves
    assert curve.kind == "slip_velocity" and float(curve.k) == 135.0
    np.testing.assert_allclose(curve.x, [1e-4, 4e-4, 9e-4, 1.6e-3], rtol=1e-15)  # ms -> s
    np.testing.assert_allclose(curve.y, [2.5e-3, 7.25e-3, 3e-3, 5e-4], rtol=1e-15)  # mm/s
    # the same name again: refused on one line, exit 2; with --force it is replaced
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1
    export.write_text(WPD.replace("2.5", "2.0"))
    assert main([*argv, "--force"]) == 0
    assert (into / "slip.csv").read_text().startswith("0.1,2.0")


def test_atomic_writer_leaves_the_old_file_and_no_temp_file_when_writing_fails(
    tmp_path, monkeypatch
):
    target = tmp_path / "result.csv"
    target.write_text("the user's data\n")

    def fail(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io_mod.os, "fsync", fail)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_text(target, "new\n", force=True)
    assert target.read_text() == "the user's data\n"
    assert sorted(os.listdir(tmp_path)) == ["result.csv"]  # the temp file is gone
    monkeypatch.undo()
    with pytest.raises(OutputExistsError, match="pass --force"):
        atomic_write_text(target, "new\n")
    assert atomic_write_text(target, "new\n", force=True).read_text() == "new\n"
