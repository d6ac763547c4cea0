"""Every command refuses an output path it cannot or must not write before doing any work:
one line naming the path and why, exit status 2."""

import os

import pytest

import fitting.cli.sweep as cli_sweep
from fitting.cli import UsageError, main
from fitting.cli._common import check_output_path

MODEL = ["--k", "134.7", "--M", "0.0109"]
SWEEP = [*MODEL, "--V-min", "1e-4", "--V-max", "1e-2", "--n-V", "3", "--no-progress"]


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "F"
    path.write_text("a user's file\n")
    return path


def _commands(a_file, tmp_path):
    below = str(a_file / "x")
    return {
        "simulate": ["simulate", *MODEL, "--V", "1e-4", "--out", below + ".csv"],
        "sweep": ["sweep", *SWEEP, "--out", below + ".csv"],
        "phase-diagram": [
            "phase-diagram", "--k-min", "100", "--k-max", "1000", "--M", "0.0109",
            "--V-min", "1e-4", "--V-max", "1e-2", "--out", below + ".png",
        ],
        "fit": ["fit", "data/synthetic", "--out", below],
        "figures": ["figures", "--out", below],
        "reproduce": ["reproduce", "--out", below],
        "data make-synthetic": ["data", "make-synthetic", below],
    }  # fmt: skip


@pytest.mark.parametrize(
    "command",
    ["simulate", "sweep", "phase-diagram", "fit", "figures", "reproduce", "data make-synthetic"],
)
def test_output_below_a_file_is_one_line_exit_2(command, a_file, tmp_path, capsys):
    assert main(_commands(a_file, tmp_path)[command]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and f"granfric {command}: error: cannot write" in err
    assert f"{a_file} is a file, not a folder" in err
    assert a_file.read_text() == "a user's file\n"


def _no_sweep(*args, **kwargs):
    raise AssertionError("the sweep ran before its output path was checked")


def test_sweep_refuses_an_existing_file_before_computing(a_file, monkeypatch, capsys):
    monkeypatch.setattr(cli_sweep, "sweep_table", _no_sweep)
    with pytest.raises(AssertionError, match="ran before"):  # the stand-in is reached
        main(["sweep", *SWEEP, "--out", str(a_file.with_suffix(".csv"))])
    existing = a_file.rename(a_file.with_suffix(".csv"))
    assert main(["sweep", *SWEEP, "--out", str(existing)]) == 2
    assert "exists; pass --force to overwrite it" in capsys.readouterr().err
    assert existing.read_text() == "a user's file\n"


def test_sweep_onto_a_folder_with_force_is_refused_before_computing(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "table.csv"
    folder.mkdir()
    monkeypatch.setattr(cli_sweep, "sweep_table", _no_sweep)
    assert main(["sweep", *SWEEP, "--out", str(folder), "--force"]) == 2
    assert "it is a folder; expected a file name" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_folder_is_named(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(UsageError, match=f"folder {locked} is not writable"):
            check_output_path(locked / "new" / "x.csv", force=True, prog="granfric simulate")
    finally:
        locked.chmod(0o700)


def test_folder_rules(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "a").write_text("")
    with pytest.raises(UsageError, match="exists and is not empty; pass --force"):
        check_output_path(tmp_path / "full", force=False, prog="p", folder=True, empty=True)
    assert check_output_path(tmp_path / "full", force=True, prog="p", folder=True, empty=True)
    assert check_output_path(tmp_path / "full", force=False, prog="p", folder=True)
    with pytest.raises(UsageError, match="exists and is not a folder"):
        check_output_path(tmp_path / "full" / "a", force=True, prog="p", folder=True)
    assert check_output_path(tmp_path / "new" / "deeper", force=False, prog="p", folder=True)
