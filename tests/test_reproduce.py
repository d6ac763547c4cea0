"""`granfric reproduce` (the main job) and `granfric figures`, end to end on the bundled data."""

import json
from pathlib import Path

import pytest

from fitting.cli import main

REPO = Path(__file__).resolve().parent.parent
FIGURES = (
    "fig2_stick_slip",
    "fig3_slip_velocity",
    "fig4_friction_loop",
    "fig5_transition",
    "fig6_amplitude_period",
)


def test_reproduce_writes_every_figure_and_the_report(tmp_path, monkeypatch, capsys):
    import matplotlib.colors

    import fitting.cli.figures as figures

    monkeypatch.chdir(REPO)  # the README runs it from the repository root
    made = []
    fig6 = figures._fig6
    monkeypatch.setattr(figures, "_fig6", lambda *a: made.append(fig6(*a)) or made[-1])
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), "--quiet"]) == 0
    # Figure 6, fitted and paper, with the data: each panel's legend names its data only
    # (the figure's legend below names the model curves), each drawn in its k's curve colour.
    assert len(made) == 2
    for ax in made[0].axes + made[1].axes:
        curves = {line.get_label(): line.get_color() for line in ax.lines if line.get_ls() == "-"}
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == ["data, $k$ = 134.7 N/m", "data, $k$ = 1077 N/m"], texts
        for line in ax.get_legend().legend_handles:
            k = line.get_label().removeprefix("data, ")
            assert matplotlib.colors.same_color(line.get_markeredgecolor(), curves[k]), k
    for name in FIGURES:
        for tag in ("_fitted", "_paper"):
            for ext in ("png", "pdf"):
                path = out / f"{name}{tag}.{ext}"
                assert path.stat().st_size > 10_000, path
    assert (out / "fit_curves.png").exists() and (out / "fit" / "report.json").exists()
    report = json.loads((out / "report.json").read_text())
    truth = {"alpha": 146.99, "b": 0.392, "F0": 0.44, "F1": 0.22}  # data/synthetic's provenance
    for name, value in truth.items():
        assert report["fit"]["params"][name] == pytest.approx(value, rel=0.03), name
        assert report["fit"]["identifiable"][name] is True
        assert report["fit"]["stderr"][name] > 0
    assert report["fit"]["converged"] is True
    assert report["paper"]["alpha"] == 146.99
    assert report["versions"]["jax"] and report["versions"]["diffrax"]
    assert report["elapsed_s"] > 0 and len(report["dataset_hash"]) == 64
    md = (out / "report.md").read_text()
    assert "| alpha |" in md and "Versions" in md
    # Nothing is overwritten without being asked.
    before = (out / "report.json").read_bytes()
    assert main(["reproduce", "--out", str(out), "--quiet"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "report.json").read_bytes() == before


def test_reproduce_without_a_dataset_is_a_one_line_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--data" in err


def test_figures_refuses_to_overwrite_and_rejects_bad_formats(tmp_path, capsys):
    target = tmp_path / "fig2_stick_slip.png"
    target.write_bytes(b"user's file")
    assert main(["figures", "--out", str(tmp_path), "--formats", "png"]) == 2
    assert "exists" in capsys.readouterr().err
    assert target.read_bytes() == b"user's file"
    assert main(["figures", "--out", str(tmp_path), "--formats", "gif"]) == 2
    assert "png and/or pdf" in capsys.readouterr().err
