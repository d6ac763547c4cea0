"""The dataset format (docs/dataset-format.md): loader, units, errors, shipped datasets."""

from __future__ import annotations

import dataclasses
import gzip
import re
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fitting import (
    CURVE_KINDS,
    UNITS,
    Curve,
    Dataset,
    DatasetError,
    dataset_hash,
    load_dataset,
)

DATA = Path(__file__).resolve().parents[1] / "data"

HEADER = 'title = "test"\nreference = "test reference"\n'

SLIP = """
[[curves]]
file = "a.csv"
kind = "slip_velocity"
x_unit = "ms"
y_unit = "mm/s"
k = 134.7
M = 0.0109
V = 113.33e-6
"""

GOOD_CSV = "0,0\n1,2\n2,3\n3,1\n"


def write(tmp_path: Path, manifest: str, files: dict[str, str | bytes] | None = None) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "dataset.toml").write_text(manifest)
    for name, content in (files or {}).items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    return tmp_path


def entry(**keys) -> str:
    """A [[curves]] block with the given keys (None: leave the key out)."""
    base = {
        "file": "a.csv",
        "kind": "slip_velocity",
        "x_unit": "ms",
        "y_unit": "mm/s",
        "k": 134.7,
        "M": 0.0109,
        "V": 113.33e-6,
    }
    base.update(keys)
    lines = ["[[curves]]"]
    for key, value in base.items():
        if value is None:
            continue
        lines.append(f"{key} = {value!r}" if not isinstance(value, str) else f'{key} = "{value}"')
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# Units and kinds

# Written out here rather than taken from UNITS, so a wrong factor in the table fails.
SI_FACTOR = {
    "s": 1.0,
    "ms": 1e-3,
    "us": 1e-6,
    "m": 1.0,
    "mm": 1e-3,
    "um": 1e-6,
    "m/s": 1.0,
    "mm/s": 1e-3,
    "um/s": 1e-6,
    "1": 1.0,
}

KIND_UNITS = {
    "deflection_series": (("s", "ms", "us"), ("m", "mm", "um")),
    "force_series": (("s", "ms", "us"), ("1",)),
    "position_series": (("s", "ms", "us"), ("m", "mm", "um")),
    "velocity_series": (("s", "ms", "us"), ("m/s", "mm/s", "um/s")),
    "slip_velocity": (("s", "ms", "us"), ("m/s", "mm/s", "um/s")),
    "friction_velocity": (("m/s", "mm/s", "um/s"), ("1",)),
    "period_vs_V": (("m/s", "mm/s", "um/s"), ("s", "ms", "us")),
    "amplitude_vs_V": (("m/s", "mm/s", "um/s"), ("m", "mm", "um")),
}

CONVERSIONS = [(kind, xu, yu) for kind, (xs, ys) in KIND_UNITS.items() for xu in xs for yu in ys]


def test_tables_cover_the_format():
    assert set(UNITS) == set(SI_FACTOR)
    assert set(CURVE_KINDS) == set(KIND_UNITS)
    for name, factor in SI_FACTOR.items():
        assert UNITS[name].to_si == factor, name
    for kind, (x_dim, y_dim, description) in CURVE_KINDS.items():
        assert {UNITS[u].dimension for u in KIND_UNITS[kind][0]} == {x_dim}, kind
        assert {UNITS[u].dimension for u in KIND_UNITS[kind][1]} == {y_dim}, kind
        assert description


@pytest.mark.parametrize(("kind", "x_unit", "y_unit"), CONVERSIONS)
def test_unit_conversion_to_si(tmp_path, kind, x_unit, y_unit):
    v = None if kind.endswith("_vs_V") else 2e-6
    manifest = HEADER + entry(kind=kind, x_unit=x_unit, y_unit=y_unit, V=v, sigma=0.5)
    write(tmp_path, manifest, {"a.csv": "1.5,-2\n2.5,4\n3.5,8.25\n"})
    curve = load_dataset(tmp_path).curves[0]
    fx, fy = SI_FACTOR[x_unit], SI_FACTOR[y_unit]
    np.testing.assert_allclose(curve.x, np.array([1.5, 2.5, 3.5]) * fx, rtol=1e-15)
    np.testing.assert_allclose(curve.y, np.array([-2.0, 4.0, 8.25]) * fy, rtol=1e-15)
    assert curve.sigma == pytest.approx(0.5 * fy, rel=1e-15)
    assert curve.x.dtype == np.float64 and curve.y.dtype == np.float64
    assert (curve.x_unit, curve.y_unit, curve.kind) == (x_unit, y_unit, kind)
    assert curve.V == v


def test_curve_fields_parsed(tmp_path):
    manifest = 'title = "T"\nreference = "R"\ng = 9.8\n' + entry(note="Fig. 11, circles")
    write(tmp_path, manifest, {"a.csv": GOOD_CSV})
    ds = load_dataset(tmp_path)
    assert isinstance(ds, Dataset)
    assert (ds.title, ds.reference, ds.g, ds.skipped) == ("T", "R", 9.8, ())
    assert ds.path == tmp_path
    (curve,) = ds.curves
    assert (curve.file, curve.k, curve.M, curve.V) == ("a.csv", 134.7, 0.0109, 113.33e-6)
    assert curve.sigma is None
    assert curve.note == "Fig. 11, circles"
    assert len(curve) == 4
    assert ds.curve("a.csv") is curve
    assert ds.of_kind("slip_velocity") == (curve,)
    assert ds.of_kind("force_series") == ()
    with pytest.raises(KeyError, match="b.csv"):
        ds.curve("b.csv")


def test_default_g_and_manifest_path(tmp_path):
    write(tmp_path, HEADER + SLIP, {"a.csv": GOOD_CSV})
    assert load_dataset(tmp_path / "dataset.toml").g == 9.81


def test_curves_are_immutable(tmp_path):
    write(tmp_path, HEADER + SLIP, {"a.csv": GOOD_CSV})
    curve = load_dataset(tmp_path).curves[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        curve.k = 1.0
    with pytest.raises(ValueError):
        curve.x[0] = 1.0


def test_curve_checks_its_invariants():
    good = dict(
        file="a.csv",
        kind="slip_velocity",
        x=[0, 1, 2],
        y=[0, 1, 0],
        sigma=None,
        k=1.0,
        M=1.0,
        V=1.0,
        x_unit="s",
        y_unit="m/s",
    )
    source = np.array([0.0, 1.0, 2.0])
    curve = Curve(**{**good, "x": source})
    source[0] = 5.0  # the curve holds its own copy
    assert curve.x[0] == 0.0
    for change in (
        {"kind": "nope"},
        {"k": 0.0},
        {"M": -1.0},
        {"V": None},
        {"y": [1, 2]},
        {"sigma": 0.0},
        {"kind": "period_vs_V"},
    ):
        with pytest.raises(ValueError):
            Curve(**{**good, **change})


def test_inline_curves_array_is_accepted(tmp_path):
    manifest = HEADER + (
        'curves = [{file = "a.csv", kind = "force_series", x_unit = "s", y_unit = "1", '
        "k = 1.0, M = 1.0, V = 1.0}]\n"
    )
    write(tmp_path, manifest, {"a.csv": GOOD_CSV})
    assert load_dataset(tmp_path).curves[0].kind == "force_series"


def test_provenance_tables(tmp_path):
    manifest = (
        HEADER
        + '[provenance]\ngenerator = "granfric"\nparams = [1.0, 2.0]\n'
        + SLIP
        + "[curves.provenance]\nalpha = 146.99\n"
    )
    write(tmp_path, manifest, {"a.csv": GOOD_CSV})
    ds = load_dataset(tmp_path)
    assert ds.provenance["generator"] == "granfric"
    assert ds.provenance["params"] == (1.0, 2.0)
    assert ds.curves[0].provenance["alpha"] == 146.99
    with pytest.raises(TypeError):
        ds.provenance["x"] = 1


# --------------------------------------------------------------------------------------
# CSV reading


@pytest.mark.parametrize(
    "content",
    [
        pytest.param("0,0\n1,2\n2,3\n", id="wpd-default-no-header"),
        pytest.param("x,y\n0,0\n1,2\n2,3\n", id="header"),
        pytest.param("Default Dataset,\nX,Y\n0,0\n1,2\n2,3\n", id="wpd-two-header-lines"),
        pytest.param("# digitised 2024\n# by me\n0,0\n1,2\n2,3\n", id="comments"),
        pytest.param("0,0\n1,2 # peak\n# gap\n2,3\n", id="inline-and-middle-comments"),
        pytest.param("0,0\n1,2\n2,3\n\n\n", id="trailing-empty-lines"),
        pytest.param("  0 , 0 \n\t1,\t2\n2 ,3   \n", id="whitespace"),
        pytest.param("0,0\r\n1,2\r\n2,3\r\n", id="crlf"),
        pytest.param("0,0\r1,2\r2,3\r", id="cr"),
        pytest.param("0,0\n   \n1,2\n  # indented comment\n2,3\n", id="blank-and-indented"),
        pytest.param("\ufeffx,y\n0,0\n1,2\n2,3", id="bom-no-final-newline"),
        pytest.param("0.0e0,0.\n1.0E+0,+2\n.2e1,3.000\n", id="number-forms"),
    ],
)
def test_csv_forms(tmp_path, content):
    write(tmp_path, HEADER + entry(x_unit="s", y_unit="m/s"), {"a.csv": content})
    curve = load_dataset(tmp_path).curves[0]
    np.testing.assert_array_equal(curve.x, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(curve.y, [0.0, 2.0, 3.0])


def test_gzipped_csv(tmp_path):
    content = gzip.compress(b"t_s,F_over_Mg\n0.0,0.25\n0.0005,0.5\n0.001,0.75\n")
    manifest = HEADER + entry(file="r.csv.gz", kind="force_series", x_unit="s", y_unit="1")
    write(tmp_path, manifest, {"r.csv.gz": content})
    curve = load_dataset(tmp_path).curves[0]
    np.testing.assert_array_equal(curve.x, [0.0, 0.0005, 0.001])
    np.testing.assert_array_equal(curve.y, [0.25, 0.5, 0.75])


def test_friction_velocity_x_need_not_increase(tmp_path):
    manifest = HEADER + entry(kind="friction_velocity", x_unit="mm/s", y_unit="1")
    write(tmp_path, manifest, {"a.csv": "0,0.6\n5,0.5\n9,0.45\n4,0.42\n0,0.4\n"})
    curve = load_dataset(tmp_path).curves[0]
    np.testing.assert_allclose(curve.x, [0, 5e-3, 9e-3, 4e-3, 0], rtol=1e-15)


def test_subdirectory_file(tmp_path):
    write(tmp_path, HEADER + entry(file="sub/a.csv"), {"sub/a.csv": GOOD_CSV})
    assert load_dataset(tmp_path).curves[0].file == "sub/a.csv"


def test_window_and_decimate(tmp_path):
    rows = "\n".join(f"{i},{i * i}" for i in range(20))  # x in ms
    manifest = HEADER + entry(t_start=2.0, t_end=13.5, decimate=3)
    write(tmp_path, manifest, {"a.csv": rows})
    curve = load_dataset(tmp_path).curves[0]
    kept = np.arange(2, 14)[::3]
    np.testing.assert_allclose(curve.x, kept * 1e-3, rtol=1e-15)
    np.testing.assert_allclose(curve.y, kept**2 * 1e-3, rtol=1e-15)
    assert curve.t_start == pytest.approx(2e-3) and curve.t_end == pytest.approx(13.5e-3)
    assert curve.decimate == 3


def test_open_ended_window(tmp_path):
    rows = "\n".join(f"{i},{i}" for i in range(10))
    write(tmp_path, HEADER + entry(t_start=6.0), {"a.csv": rows})
    np.testing.assert_allclose(load_dataset(tmp_path).curves[0].x, [6e-3, 7e-3, 8e-3, 9e-3])


# --------------------------------------------------------------------------------------
# Pending entries


def test_pending_entry_with_missing_file_is_skipped(tmp_path):
    manifest = (
        HEADER
        + SLIP
        + entry(file="later.csv", status="pending", V=None, note="Nasuno Fig. 11, V unknown")
    )
    write(tmp_path, manifest, {"a.csv": GOOD_CSV})
    ds = load_dataset(tmp_path)
    assert [c.file for c in ds.curves] == ["a.csv"]
    ((file, reason),) = ds.skipped
    assert file == "later.csv"
    assert "pending" in reason and "Nasuno Fig. 11, V unknown" in reason


def test_pending_entry_may_omit_k_m_v(tmp_path):
    manifest = HEADER + entry(status="pending", k=None, M=None, V=None)
    write(tmp_path, manifest)
    ds = load_dataset(tmp_path)
    assert ds.curves == () and ds.skipped[0][0] == "a.csv"


def test_pending_entry_whose_file_exists_is_loaded(tmp_path):
    write(tmp_path, HEADER + entry(status="pending"), {"a.csv": GOOD_CSV})
    ds = load_dataset(tmp_path)
    assert [c.file for c in ds.curves] == ["a.csv"] and ds.skipped == ()


def test_pending_entry_with_file_needs_its_values(tmp_path):
    write(tmp_path, HEADER + entry(status="pending", V=None), {"a.csv": GOOD_CSV})
    with pytest.raises(DatasetError, match="missing required key 'V'"):
        load_dataset(tmp_path)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"kind": "nope"}, "unknown kind"),
        ({"k": -1.0, "V": None}, "k must be > 0"),
        ({"x_unit": "m"}, "x_unit 'm' is a length unit"),
    ],
)
def test_pending_entry_is_still_checked(tmp_path, change, needle):
    write(tmp_path, HEADER + entry(status="pending", **change))
    with pytest.raises(DatasetError, match=needle):
        load_dataset(tmp_path)


# --------------------------------------------------------------------------------------
# Errors


def _manifest_case(manifest, needle, line=None, files=None):
    return (manifest, files if files is not None else {"a.csv": GOOD_CSV}, needle, line)


MANIFEST_ERRORS = {
    "malformed-toml": _manifest_case(HEADER + "[[curves]]\nfile = a.csv\n", "malformed TOML", 4),
    "unterminated-string": _manifest_case('title = "x\nreference = "r"\n', "malformed TOML", 1),
    "missing-title": _manifest_case(
        'reference = "r"\n' + SLIP, "missing required top-level key 'title'"
    ),
    "missing-reference": _manifest_case('title = "t"\n' + SLIP, "'reference'"),
    "empty-title": _manifest_case(
        'title = ""\nreference = "r"\n' + SLIP, "title must be a non-empty string", 1
    ),
    "unknown-top-level-key": _manifest_case(
        HEADER + "tittle = 1\n" + SLIP, "unknown top-level key 'tittle'", 3
    ),
    "g-nonpositive": _manifest_case(HEADER + "g = 0\n" + SLIP, "g (gravitational acceleration", 3),
    "no-curves": _manifest_case(HEADER, "no [[curves]] entries"),
    "curves-not-tables": _manifest_case(HEADER + "curves = [1, 2]\n", "array of tables"),
    "unknown-kind": _manifest_case(
        HEADER + entry(kind="slip"),
        "unknown kind 'slip'; allowed kinds: deflection_series, force_series",
        5,
    ),
    "unknown-x-unit": _manifest_case(
        HEADER + entry(x_unit="sec"),
        "unknown x_unit 'sec'; allowed for slip_velocity (time): s, ms, us",
        6,
    ),
    "unknown-y-unit": _manifest_case(
        HEADER + entry(y_unit="cm/s"), "allowed for slip_velocity (velocity): m/s, mm/s, um/s", 7
    ),
    "wrong-dimension": _manifest_case(
        HEADER + entry(y_unit="mm"),
        "y_unit 'mm' is a length unit, but slip_velocity needs velocity",
        7,
    ),
    "dimensionless-for-length": _manifest_case(
        HEADER + entry(kind="deflection_series", y_unit="1"), "is a dimensionless unit", 7
    ),
    "missing-file-key": _manifest_case(HEADER + entry(file=None), "missing required key 'file'", 3),
    "missing-kind": _manifest_case(HEADER + entry(kind=None), "missing required key 'kind'", 3),
    "missing-x-unit": _manifest_case(HEADER + entry(x_unit=None), "missing required key 'x_unit'"),
    "missing-y-unit": _manifest_case(HEADER + entry(y_unit=None), "missing required key 'y_unit'"),
    "missing-k": _manifest_case(
        HEADER + entry(k=None), "missing required key 'k' (spring constant, N/m)"
    ),
    "missing-M": _manifest_case(
        HEADER + entry(M=None), "missing required key 'M' (plate mass, kg)"
    ),
    "missing-V": _manifest_case(
        HEADER + entry(V=None), "missing required key 'V' (drive speed, m/s)"
    ),
    "V-for-vs-V-kind": _manifest_case(
        HEADER + entry(kind="period_vs_V", x_unit="um/s", y_unit="s"),
        "V must be omitted for kind 'period_vs_V'",
        10,
    ),
    "k-zero": _manifest_case(HEADER + entry(k=0.0), "k must be > 0, got 0.0", 8),
    "k-negative": _manifest_case(HEADER + entry(k=-134.7), "k must be > 0", 8),
    "M-zero": _manifest_case(HEADER + entry(M=0), "M must be > 0", 9),
    "V-negative": _manifest_case(HEADER + entry(V=-1e-6), "V must be > 0", 10),
    "sigma-zero": _manifest_case(HEADER + entry(sigma=0.0), "sigma must be > 0", 11),
    "k-string": _manifest_case(
        HEADER + entry(k="134.7"), "k (spring constant, N/m) must be a number, got '134.7'", 8
    ),
    "k-bool": _manifest_case(
        HEADER + SLIP.replace("k = 134.7", "k = true"), "must be a number, got True"
    ),
    "k-inf": _manifest_case(HEADER + SLIP.replace("k = 134.7", "k = inf"), "must be finite"),
    "k-nan": _manifest_case(HEADER + SLIP.replace("k = 134.7", "k = nan"), "must be finite"),
    "unknown-entry-key": _manifest_case(
        HEADER + entry(sigam=0.1), "unknown key 'sigam'; allowed keys: file, kind", 11
    ),
    "bad-status": _manifest_case(
        HEADER + entry(status="done"), "status must be one of ready, pending", 11
    ),
    "missing-csv": _manifest_case(
        HEADER + SLIP, 'does not exist (mark the entry status = "pending"', 5, files={}
    ),
    "pending-not-enough-missing-kind": _manifest_case(
        HEADER + entry(status="pending", kind=None), "missing required key 'kind'", files={}
    ),
    "duplicate-file": _manifest_case(
        HEADER + SLIP + SLIP, "curves[1] (a.csv): file already listed in curves[0]", 14
    ),
    "path-escape": _manifest_case(
        HEADER + entry(file="../a.csv"), "must be a path inside the dataset directory", 4
    ),
    "absolute-path": _manifest_case(
        HEADER + entry(file="/etc/a.csv"), "must be a path inside the dataset directory"
    ),
    "window-order": _manifest_case(
        HEADER + entry(t_start=3.0, t_end=1.0), "t_start (3.0) must be less than t_end (1.0)"
    ),
    "window-on-velocity-x": _manifest_case(
        HEADER + entry(kind="friction_velocity", x_unit="mm/s", y_unit="1", t_start=1.0),
        "t_start applies only to kinds whose x is time",
    ),
    "decimate-zero": _manifest_case(
        HEADER + entry(decimate=0), "decimate must be a positive integer, got 0"
    ),
    "decimate-float": _manifest_case(
        HEADER + entry(decimate=2.0), "decimate must be a positive integer, got 2.0"
    ),
    "window-too-small": _manifest_case(
        HEADER + entry(t_start=0.5, t_end=1.5), "only 1 point(s) left after t_start/t_end/decimate"
    ),
    "provenance-not-table": _manifest_case(
        HEADER + "provenance = 3\n" + SLIP, "provenance must be a table", 3
    ),
}


@pytest.mark.parametrize(
    ("manifest", "files", "needle", "line"), MANIFEST_ERRORS.values(), ids=MANIFEST_ERRORS.keys()
)
def test_manifest_errors(tmp_path, manifest, files, needle, line):
    write(tmp_path, manifest, files)
    with pytest.raises(DatasetError) as info:
        load_dataset(tmp_path)
    error = info.value
    assert isinstance(error, ValueError)
    message = str(error)
    assert needle in message
    assert "\n" not in message
    assert error.file is not None
    if line is not None:
        assert error.line == line, message
        assert f":{line}: " in message


CSV_ERRORS = {
    "non-numeric-cell": ("0,0\n1,abc\n2,3\n", 2, "non-numeric cell 'abc'"),
    "non-numeric-first-cell": ("0,0\n1,2\n2x,3\n", 3, "non-numeric cell '2x'"),
    "text-in-first-row-with-number": ("x,1\n1,2\n2,3\n", 1, "non-numeric cell 'x'"),
    "header-after-data": ("0,0\nx,y\n1,2\n2,3\n", 2, "non-numeric cell 'x'"),
    "nan": ("0,0\n1,nan\n2,3\n", 2, "non-finite value"),
    "inf": ("# c\n0,0\n1,2\n2,-inf\n", 4, "non-finite value"),
    "three-columns": (
        "0,0,0\n1,2,0\n2,3,0\n",
        1,
        "expected 2 comma-separated columns (x, y), found 3",
    ),
    "ragged": ("0,0\n1,2,5\n2,3\n", 2, "found 3"),
    "one-column": ("0\n1\n2\n", 1, "found 1"),
    "space-separated": ("0 0\n1 2\n2 3\n", 1, "found 1 in '0 0' (separator: comma"),
    "decimal-comma": ("0,5,1,5\n1,5,2,5\n2,5,3,5\n", 1, "decimal mark: point"),
    "empty-cell": ("0,0\n1,\n2,3\n", 2, "non-numeric cell ''"),
    "too-few-points": ("x,y\n0,0\n1,2\n", None, "only 2 data point(s); a curve needs at least 3"),
    "no-data": ("x,y\n# nothing\n", None, "no data rows"),
    "empty-file": ("", None, "no data rows"),
    "three-header-lines": ("a\nb\nc\n0,0\n1,1\n2,2\n", 3, "at most 2 header lines"),
    "x-decreasing": (
        "0,0\n2,2\n1,3\n3,4\n",
        3,
        "x is not strictly increasing: 1.0 follows 2.0 (line 2)",
    ),
    "x-repeated": ("# c\n0,0\n1,2\n1,3\n", 4, "x is not strictly increasing"),
}


@pytest.mark.parametrize(("content", "line", "needle"), CSV_ERRORS.values(), ids=CSV_ERRORS.keys())
def test_csv_errors(tmp_path, content, line, needle):
    write(tmp_path, HEADER + SLIP, {"a.csv": content})
    with pytest.raises(DatasetError) as info:
        load_dataset(tmp_path)
    message = str(info.value)
    assert needle in message
    assert "\n" not in message
    assert info.value.file == str(tmp_path / "a.csv")
    assert info.value.line == line
    prefix = f"{tmp_path / 'a.csv'}:{line}: " if line is not None else f"{tmp_path / 'a.csv'}: "
    assert message.startswith(prefix), message


@pytest.mark.parametrize(
    "kind",
    [
        "deflection_series",
        "force_series",
        "position_series",
        "velocity_series",
        "slip_velocity",
        "period_vs_V",
        "amplitude_vs_V",
    ],
)
def test_every_ordered_kind_needs_increasing_x(tmp_path, kind):
    x_dim, y_dim, _ = CURVE_KINDS[kind]
    x_unit = {"time": "s", "velocity": "m/s"}[x_dim]
    y_unit = {"time": "s", "length": "m", "velocity": "m/s", "dimensionless": "1"}[y_dim]
    v = None if kind.endswith("_vs_V") else 1.0
    write(
        tmp_path,
        HEADER + entry(kind=kind, x_unit=x_unit, y_unit=y_unit, V=v),
        {"a.csv": "1,1\n2,2\n0,3\n"},
    )
    with pytest.raises(DatasetError, match="not strictly increasing"):
        load_dataset(tmp_path)


def test_errors_in_large_files_name_the_line(tmp_path):
    rows = [f"{i * 0.0005:.4f},{i % 7 * 0.1:.2f}" for i in range(50_000)]
    rows[41_234] = "20.6170,oops"
    write(
        tmp_path,
        HEADER + entry(kind="force_series", x_unit="s", y_unit="1"),
        {"a.csv": "t_s,F_over_Mg\n" + "\n".join(rows) + "\n"},
    )
    with pytest.raises(DatasetError) as info:
        load_dataset(tmp_path)
    assert info.value.line == 41_234 + 2
    assert "'oops'" in str(info.value)


def test_corrupt_gzip(tmp_path):
    manifest = HEADER + entry(file="r.csv.gz", kind="force_series", x_unit="s", y_unit="1")
    write(tmp_path, manifest, {"r.csv.gz": b"not gzip at all"})
    with pytest.raises(DatasetError, match=r"r\.csv\.gz: cannot decompress"):
        load_dataset(tmp_path)


def test_non_utf8_csv(tmp_path):
    write(tmp_path, HEADER + SLIP, {"a.csv": b"0,0\n1,\xff\n2,3\n"})
    with pytest.raises(DatasetError, match="not UTF-8"):
        load_dataset(tmp_path)


def test_missing_manifest(tmp_path):
    with pytest.raises(DatasetError, match="no dataset.toml found"):
        load_dataset(tmp_path)
    with pytest.raises(DatasetError, match="not a dataset"):
        load_dataset(tmp_path / "nothing-here")


# --------------------------------------------------------------------------------------
# Hash


def test_dataset_hash_is_stable_and_sensitive(tmp_path):
    a = write(tmp_path / "a", HEADER + SLIP, {"a.csv": GOOD_CSV, "README.md": "hello"})
    b = tmp_path / "b"
    shutil.copytree(a, b)
    first = dataset_hash(a)
    assert re.fullmatch(r"[0-9a-f]{64}", first)
    assert dataset_hash(b) == first == dataset_hash(a / "dataset.toml")
    (b / "README.md").write_text("changed")
    assert dataset_hash(b) == first
    (b / "a.csv").write_text(GOOD_CSV.replace("3,1", "3,2"))
    assert dataset_hash(b) != first
    (b / "a.csv").write_text(GOOD_CSV)
    (b / "dataset.toml").write_text(HEADER + SLIP + "# comment\n")
    assert dataset_hash(b) != first


# --------------------------------------------------------------------------------------
# Shipped datasets

# From the paper's captions and text (Furukawa & Hayakawa), written out independently of
# data/nasuno1998/dataset.toml: file -> (kind, k, M, V); None where the paper gives none.
NASUNO = {
    "fig03_deflection_V113um.csv": ("deflection_series", 134.7, 0.0109, 113.33e-6),
    "fig03_position_V113um.csv": ("position_series", 134.7, 0.0109, 113.33e-6),
    "fig03_velocity_V113um.csv": ("velocity_series", 134.7, 0.0109, 113.33e-6),
    "fig11_slip_velocity_1.csv": ("slip_velocity", 135.0, 0.0109, None),
    "fig13_friction_velocity_V113um.csv": ("friction_velocity", 134.7, 0.0109, 113.33e-6),
    "fig07a_deflection_V5.67um.csv": ("deflection_series", 1077.0, 0.0109, 5.67e-6),
    "fig07b_deflection_V5.67mm.csv": ("deflection_series", 1077.0, 0.0109, 5.67e-3),
    "fig07c_deflection_steady.csv": ("deflection_series", 1077.0, 0.0109, None),
    "fig08_period_k135.csv": ("period_vs_V", 135.0, None, None),
    "fig08_period_other_k.csv": ("period_vs_V", None, None, None),
    "fig08_amplitude_other_k.csv": ("amplitude_vs_V", None, None, None),
}


def test_nasuno1998_lists_every_compared_figure_as_pending():
    directory = DATA / "nasuno1998"
    ds = load_dataset(directory)
    assert ds.curves == ()
    assert [file for file, _ in ds.skipped] == list(NASUNO)
    assert "Phys. Rev. E 58, 2161 (1998)" in ds.reference
    assert "cond-mat/9807018" in ds.reference
    manifest = tomllib.loads((directory / "dataset.toml").read_text())
    for item in manifest["curves"]:
        kind, k, M, V = NASUNO[item["file"]]
        assert item["status"] == "pending"
        assert not (directory / item["file"]).exists()
        assert (item["kind"], item.get("k"), item.get("M"), item.get("V")) == (kind, k, M, V)
        if None in (k, M, V) and not (kind.endswith("_vs_V") and V is None and None not in (k, M)):
            assert "omitted" in item["note"], item["file"]
    readme = (directory / "README.md").read_text()
    for name in NASUNO:
        assert name in readme
    assert "WebPlotDigitizer" in readme and "import_wpd" in readme


def _colas_table() -> dict[str, int]:
    readme = (DATA / "colas2019" / "README.md").read_text()
    rows = re.findall(r"^\| (k\d+_V\d+\.csv\.gz) \| (\d+) \| (\d+) \| (\d+) \|", readme, re.M)
    return {file: (int(k), int(v), int(n)) for file, k, v, n in rows}


@pytest.fixture(scope="module")
def colas():
    return load_dataset(DATA / "colas2019")


def test_colas2019_matches_its_readme(colas):
    table = _colas_table()
    assert len(table) == 6
    assert [c.file for c in colas.curves] == list(table)
    assert colas.skipped == ()
    for curve in colas.curves:
        k_file, v_file = map(int, re.fullmatch(r"k(\d+)_V(\d+)\.csv\.gz", curve.file).groups())
        k_readme, v_readme, samples = table[curve.file]
        assert (k_file, v_file) == (k_readme, v_readme)
        assert curve.kind == "force_series"
        assert curve.k == k_file
        assert curve.V == pytest.approx(v_file * 1e-6, rel=1e-15)
        assert curve.M == 0.0307
        assert len(curve) == samples
        assert np.allclose(np.diff(curve.x), 0.5e-3, atol=1e-9)  # sampled at 2 kHz
        assert np.all(np.isfinite(curve.y)) and 0.0 < np.median(curve.y) < 2.0


def test_colas2019_values(colas):
    curve = colas.curve("k168_V42.csv.gz")
    with gzip.open(DATA / "colas2019" / "k168_V42.csv.gz", "rt") as handle:
        lines = [next(handle) for _ in range(3)]
    assert lines[0].strip() == "t_s,F_over_Mg"
    for row, line in enumerate(lines[1:]):
        t, f = map(float, line.split(","))
        assert (curve.x[row], curve.y[row]) == (t, f)


def test_colas2019_ships_licence_and_attribution():
    directory = DATA / "colas2019"
    assert (directory / "LICENSE-CeCILL-B-en.txt").is_file()
    readme = (directory / "README.md").read_text()
    assert "Colas" in readme and "CeCILL-B" in readme and "npusteln/stickslip" in readme
    total = sum(p.stat().st_size for p in directory.iterdir())
    assert total < 6_000_000


SHARED = Path("/work/shared/data/colas2019")


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared source copy not available")
def test_colas2019_files_are_the_shared_recordings():
    for source in SHARED.glob("*.csv.gz"):
        assert (DATA / "colas2019" / source.name).read_bytes() == source.read_bytes()


def test_fit_problem_refuses_an_empty_curve_by_name():
    """A window cut outside a recording's time range leaves no points: a clear error
    naming the curve, before anything is traced."""
    import fitting

    ds = fitting.load_dataset(DATA / "synthetic")
    c = ds.curve("force_series_fig2.csv")
    empty = dataclasses.replace(c, x=c.x[:0], y=c.y[:0])
    with pytest.raises(ValueError, match=r"force_series_fig2\.csv: the curve has no points"):
        fitting.FitProblem(dataclasses.replace(ds, curves=(empty,)))
