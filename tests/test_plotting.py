"""Figures: labelled axes with units, log axes, legends; saving never overwrites silently."""

import re

import numpy as np
import pytest

import granfric as gf

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_plotting")

P = gf.FrictionParams.paper()
M = 0.0109
UNIT = re.compile(r"\((m/s|N/m|µm|s)\)")


def _check_axes(ax):
    for label in (ax.get_xlabel(), ax.get_ylabel()):
        assert UNIT.search(label), label
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"


@pytest.fixture(scope="module")
def phase():
    # 2 k x 7 V, chunk 7: the compiled shape the other sweep tests use.
    return gf.plot_phase_diagram(P, M, [134.7, 1077.0], np.geomspace(1e-4, 2e-2, 7), chunk_size=7)


def test_phase_diagram_axes_legend_and_vc(phase):
    (ax,) = phase.axes
    _check_axes(ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"stick slip", "oscillatory", "steady sliding"} <= set(labels)
    assert any("V_c" in t for t in labels)
    data = phase.granfric_data
    np.testing.assert_allclose(data["Vc"][1], float(gf.critical_velocity(P, 1077.0, M)), rtol=1e-12)
    # The V_c line separates steady sliding from the rest in the drawn grid.
    sliding = data["regime_code"] == 2
    np.testing.assert_array_equal(sliding, data["V"][None, :] >= data["Vc"][:, None])


def test_transition_curves_end_at_vc():
    V = np.geomspace(1e-4, 2e-2, 6)  # + one end point per k: 2 x 7 points in one sweep
    fig = gf.plot_transition_curves(P, M, [134.7, 1077.0], V, chunk_size=7)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        _check_axes(ax)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "$k$ = 134.7 N/m" in labels and any("V_c" in t for t in labels)
    for curve, vc in zip(fig.granfric_data["curves"], fig.granfric_data["Vc"], strict=True):
        assert curve["V"][-1] == pytest.approx(vc, rel=1e-5) and np.all(curve["V"] <= vc)
        assert np.all(np.isfinite(curve["amplitude"])) and curve["amplitude"][-1] > 0


def test_save_figure_writes_png_and_pdf_and_refuses_to_overwrite(tmp_path, phase):
    base = tmp_path / "out" / "phase"
    paths = gf.save_figure(phase, base)
    assert [p.name for p in paths] == ["phase.png", "phase.pdf"]
    assert paths[0].read_bytes()[:4] == b"\x89PNG" and paths[1].read_bytes()[:4] == b"%PDF"
    paths[0].write_bytes(b"keep")
    with pytest.raises(FileExistsError, match="force"):
        gf.save_figure(phase, base)
    assert paths[0].read_bytes() == b"keep"
    gf.save_figure(phase, base, formats=("png",), force=True)
    assert paths[0].read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="format"):
        gf.save_figure(phase, tmp_path / "x", formats=("docx",))
    assert not list(tmp_path.glob("x*")) and not list(tmp_path.glob(".*tmp"))
