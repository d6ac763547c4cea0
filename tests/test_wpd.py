"""The WebPlotDigitizer importer: validation first, atomic writes, comment-preserving edits."""

from __future__ import annotations

import gzip
import os
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

import granfric._io as atomic_io
from fitting import DatasetError, dataset_hash, import_wpd, load_dataset

DATA = Path(__file__).resolve().parents[1] / "data"

WPD_NO_HEADER = "0.1,2.5\n0.4,7.25\n0.9,3\n1.6,0.5\n"
WPD_HEADER = "x,y\n0.1,2.5\n0.4,7.25\n0.9,3\n1.6,0.5\n"
WPD_TWO_HEADERS = "Default Dataset,\nX,Y\n0.1,2.5\n0.4,7.25\n0.9,3\n1.6,0.5\n\n"

SLIP = dict(kind="slip_velocity", x_unit="ms", y_unit="mm/s", k=135.0, M=0.0109, V=113.33e-6)

USER_MANIFEST = """\
# My hand-written manifest.   Odd spacing and comments must survive.
title = "mine"   # inline comment
reference = "someone 2024"

# --- the first curve
[[curves]]
file = "first.csv"
kind = "deflection_series"
x_unit = "s"
y_unit = "um"
k = 1077   # integer on purpose
M = 0.0109
V = 5.67e-6
note = "kept"

# --- a placeholder between two entries
[[curves]]
file = "second.csv"
status = "pending"
# the V of this curve is still unknown
kind = "slip_velocity"
x_unit = "ms"
y_unit = "mm/s"
k = 135.0   # caption value
note = "Nasuno Fig. 11, V to be read"

# --- the last curve
[[curves]]
file = "third.csv"
kind = "force_series"
x_unit = "s"
y_unit = "1"
k = 168
M = 0.0307
V = 42e-6
# trailing comment of the file
"""


def export(tmp_path: Path, content: str = WPD_NO_HEADER, name: str = "Default Dataset.csv"):
    path = tmp_path / "exports" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(content)
    return path


def snapshot(directory: Path) -> dict[str, bytes]:
    if not directory.exists():
        return {}
    return {
        str(p.relative_to(directory)): p.read_bytes() for p in directory.rglob("*") if p.is_file()
    }


@pytest.fixture
def user_dataset(tmp_path):
    directory = tmp_path / "ds"
    directory.mkdir()
    (directory / "dataset.toml").write_text(USER_MANIFEST)
    (directory / "first.csv").write_text("0,1\n1,2\n2,3\n")
    (directory / "third.csv").write_text("t,F\n0,0.1\n1,0.2\n2,0.3\n")
    return directory


def test_create_new_dataset(tmp_path):
    into = tmp_path / "new" / "dataset"
    path = import_wpd(
        export(tmp_path), into, **SLIP, sigma=0.1, note="Fig. 11, circles", file_name="slip.csv"
    )
    assert path == into / "slip.csv"
    assert path.read_text() == WPD_NO_HEADER  # copied byte for byte
    manifest = (into / "dataset.toml").read_text()
    assert "TODO" in manifest
    ds = load_dataset(into)
    (curve,) = ds.curves
    np.testing.assert_allclose(curve.x, [0.1e-3, 0.4e-3, 0.9e-3, 1.6e-3], rtol=1e-15)
    np.testing.assert_allclose(curve.y, [2.5e-3, 7.25e-3, 3e-3, 0.5e-3], rtol=1e-15)
    assert (curve.k, curve.M, curve.V) == (135.0, 0.0109, 113.33e-6)
    assert curve.sigma == pytest.approx(0.1e-3)
    assert curve.note == "Fig. 11, circles"
    assert [p.name for p in into.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize(
    "content",
    [WPD_NO_HEADER, WPD_HEADER, WPD_TWO_HEADERS],
    ids=["no-header", "header", "two-header-lines"],
)
def test_wpd_export_forms(tmp_path, content):
    into = tmp_path / "ds"
    import_wpd(export(tmp_path, content), into, **SLIP)
    (curve,) = load_dataset(into).curves
    np.testing.assert_allclose(curve.y, [2.5e-3, 7.25e-3, 3e-3, 0.5e-3], rtol=1e-15)


def test_default_file_name(tmp_path):
    path = import_wpd(export(tmp_path), tmp_path / "ds", **SLIP)
    assert path.name == "slip_velocity_k135_V113.33um.csv"
    kind = dict(kind="period_vs_V", x_unit="um/s", y_unit="s", k=1077.0, M=0.0109)
    assert import_wpd(export(tmp_path), tmp_path / "ds", **kind).name == "period_vs_V_k1077.csv"


def test_gzipped_export(tmp_path):
    source = tmp_path / "e.csv.gz"
    source.write_bytes(gzip.compress(WPD_HEADER.encode()))
    path = import_wpd(source, tmp_path / "ds", **SLIP, file_name="s.csv.gz")
    assert path.read_bytes() == source.read_bytes()
    assert len(load_dataset(tmp_path / "ds").curves[0]) == 4
    with pytest.raises(DatasetError, match=r"ending in \.csv\.gz"):
        import_wpd(source, tmp_path / "ds", **SLIP, file_name="s.csv")


def test_append_keeps_the_manifest_text(user_dataset, tmp_path):
    before = (user_dataset / "dataset.toml").read_text()
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="fourth.csv", note='say "hi"')
    after = (user_dataset / "dataset.toml").read_text()
    assert after.startswith(before)  # appended, nothing rewritten
    ds = load_dataset(user_dataset)
    assert [c.file for c in ds.curves] == ["first.csv", "third.csv", "fourth.csv"]
    assert ds.curve("fourth.csv").note == 'say "hi"'
    assert ds.skipped[0][0] == "second.csv"


def test_append_to_manifest_without_final_newline(tmp_path):
    into = tmp_path / "ds"
    import_wpd(export(tmp_path), into, **SLIP, file_name="a.csv")
    manifest = into / "dataset.toml"
    manifest.write_text(manifest.read_text().rstrip("\n") + "  # no newline at the end")
    import_wpd(export(tmp_path), into, **SLIP, file_name="b.csv")
    assert [c.file for c in load_dataset(into).curves] == ["a.csv", "b.csv"]
    assert "# no newline at the end\n" in manifest.read_text()


def test_refuses_to_overwrite(user_dataset, tmp_path):
    before = snapshot(user_dataset)
    with pytest.raises(DatasetError) as info:
        import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="first.csv")
    message = str(info.value)
    assert str(user_dataset / "first.csv") in message and "force" in message
    assert "\n" not in message
    assert snapshot(user_dataset) == before


def test_force_replaces_file_and_updates_its_entry(user_dataset, tmp_path):
    lines_before = (user_dataset / "dataset.toml").read_text().split("\n")
    new = dict(kind="deflection_series", x_unit="ms", y_unit="mm", k=1000.0, M=0.02, V=1e-5)
    import_wpd(export(tmp_path), user_dataset, **new, file_name="first.csv", force=True)
    text = (user_dataset / "dataset.toml").read_text()
    assert text.count('file = "first.csv"') == 1
    assert text.count("[[curves]]") == 3
    entries = tomllib.loads(text)["curves"]
    assert entries[0] == {
        "file": "first.csv",
        "kind": "deflection_series",
        "x_unit": "ms",
        "y_unit": "mm",
        "k": 1000.0,
        "M": 0.02,
        "V": 1e-5,
        "note": "kept",
    }
    # Every line outside the first block is as it was, in order.
    old_block = lines_before[5:14]
    assert old_block[0] == "[[curves]]" and old_block[-1] == 'note = "kept"'
    lines_after = text.split("\n")
    start = lines_after.index("[[curves]]")
    assert lines_after[:start] == lines_before[:5]
    end = start + 1 + len(entries[0])
    assert lines_after[end:] == lines_before[14:]
    assert (user_dataset / "first.csv").read_text() == WPD_NO_HEADER
    curve = load_dataset(user_dataset).curve("first.csv")
    assert (curve.k, curve.M, curve.V, curve.kind) == (1000.0, 0.02, 1e-5, "deflection_series")


def test_force_twice_does_not_duplicate(user_dataset, tmp_path):
    for k in (1.0, 2.0, 3.0):
        import_wpd(
            export(tmp_path), user_dataset, **{**SLIP, "k": k}, file_name="third.csv", force=True
        )
    text = (user_dataset / "dataset.toml").read_text()
    assert text.count('file = "third.csv"') == 1
    assert load_dataset(user_dataset).curve("third.csv").k == 3.0
    assert text.rstrip().endswith("# trailing comment of the file")


def test_filling_a_pending_entry_keeps_its_comments_and_note(user_dataset, tmp_path):
    before = (user_dataset / "dataset.toml").read_text()
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="second.csv")
    text = (user_dataset / "dataset.toml").read_text()
    assert "# the V of this curve is still unknown" in text
    assert "# --- a placeholder between two entries" in text
    assert "status" not in text
    assert text.count('file = "second.csv"') == 1
    assert text.split("[[curves]]")[0] == before.split("[[curves]]")[0]
    assert text.split("[[curves]]")[1] == before.split("[[curves]]")[1]
    assert text.split("[[curves]]")[3] == before.split("[[curves]]")[3]
    ds = load_dataset(user_dataset)
    assert ds.skipped == ()
    assert [c.file for c in ds.curves] == ["first.csv", "second.csv", "third.csv"]
    assert ds.curve("second.csv").note == "Nasuno Fig. 11, V to be read"
    assert ds.curve("second.csv").V == 113.33e-6


def test_force_on_orphan_file_appends(user_dataset, tmp_path):
    (user_dataset / "orphan.csv").write_text("junk")
    with pytest.raises(DatasetError, match="already exists"):
        import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="orphan.csv")
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="orphan.csv", force=True)
    assert load_dataset(user_dataset).curves[-1].file == "orphan.csv"


def test_fill_a_shipped_nasuno_entry(tmp_path):
    into = tmp_path / "nasuno1998"
    shutil.copytree(DATA / "nasuno1998", into)
    import_wpd(
        export(tmp_path, "0,1\n1,2\n2,3\n"),
        into,
        kind="deflection_series",
        x_unit="s",
        y_unit="um",
        k=1077.0,
        M=0.0109,
        V=5.67e-6,
        file_name="fig07a_deflection_V5.67um.csv",
    )
    ds = load_dataset(into)
    assert [c.file for c in ds.curves] == ["fig07a_deflection_V5.67um.csv"]
    assert len(ds.skipped) == 10
    assert "Fig. 5(a)" in ds.curves[0].note
    assert (into / "README.md").read_bytes() == (DATA / "nasuno1998" / "README.md").read_bytes()


def _bad_calls(tmp_path):
    good = export(tmp_path)
    return {
        "non-numeric-export": (
            dict(export_csv=export(tmp_path, "0,1\n1,x\n2,3\n", "bad.csv")),
            "bad.csv:2: non-numeric cell 'x'",
        ),
        "unsorted-export": (
            dict(export_csv=export(tmp_path, "0,1\n2,1\n1,3\n", "u.csv")),
            "u.csv:3: x is not strictly increasing",
        ),
        "too-few-points": (
            dict(export_csv=export(tmp_path, "0,1\n1,2\n", "few.csv")),
            "only 2 data point(s)",
        ),
        "missing-export": (dict(export_csv=tmp_path / "nope.csv"), "export not found"),
        "unknown-kind": (dict(export_csv=good, kind="slip"), "unknown kind 'slip'"),
        "wrong-unit": (dict(export_csv=good, y_unit="mm"), "y_unit 'mm' is a length unit"),
        "unknown-unit": (dict(export_csv=good, x_unit="sec"), "unknown x_unit 'sec'"),
        "missing-V": (dict(export_csv=good, V=None), "missing required key 'V'"),
        "k-negative": (dict(export_csv=good, k=-1.0), "k must be > 0"),
        "M-zero": (dict(export_csv=good, M=0.0), "M must be > 0"),
        "sigma-zero": (dict(export_csv=good, sigma=0.0), "sigma must be > 0"),
        "k-nan": (dict(export_csv=good, k=float("nan")), "must be finite"),
        "V-for-vs-V": (
            dict(export_csv=good, kind="period_vs_V", x_unit="um/s", y_unit="s"),
            "V must be omitted",
        ),
        "path-in-name": (dict(export_csv=good, file_name="../x.csv"), "file_name must be"),
        "wrong-suffix": (dict(export_csv=good, file_name="x.txt"), "ending in .csv"),
        "hidden-name": (dict(export_csv=good, file_name=".x.csv"), "file_name must be"),
        "note-not-text": (dict(export_csv=good, note=3), "note must be a non-empty string"),
    }


@pytest.mark.parametrize(
    "case",
    [
        "non-numeric-export",
        "unsorted-export",
        "too-few-points",
        "missing-export",
        "unknown-kind",
        "wrong-unit",
        "unknown-unit",
        "missing-V",
        "k-negative",
        "M-zero",
        "sigma-zero",
        "k-nan",
        "V-for-vs-V",
        "path-in-name",
        "wrong-suffix",
        "hidden-name",
        "note-not-text",
    ],
)
def test_failing_validation_leaves_dataset_untouched(user_dataset, tmp_path, case):
    changes, needle = _bad_calls(tmp_path)[case]
    args = {**SLIP, "file_name": "new.csv", **changes}
    for into in (user_dataset, tmp_path / "not-yet"):
        before = snapshot(into)
        with pytest.raises(DatasetError) as info:
            import_wpd(into=into, **args)
        assert needle in str(info.value)
        assert "\n" not in str(info.value)
        assert snapshot(into) == before
        assert into.exists() == (into == user_dataset)


def test_malformed_manifest_is_reported_and_kept(user_dataset, tmp_path):
    manifest = user_dataset / "dataset.toml"
    manifest.write_text(USER_MANIFEST + "[[curves]\n")
    before = snapshot(user_dataset)
    with pytest.raises(DatasetError, match=r"dataset\.toml:\d+: malformed TOML"):
        import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="new.csv")
    assert snapshot(user_dataset) == before


def test_inline_curves_array_is_not_edited(tmp_path):
    into = tmp_path / "ds"
    into.mkdir()
    (into / "dataset.toml").write_text(
        'title = "t"\nreference = "r"\ncurves = [{file = "a.csv", kind = "force_series", '
        'x_unit = "s", y_unit = "1", k = 1.0, M = 1.0, V = 1.0, status = "pending"}]\n'
    )
    before = snapshot(into)
    for name in ("b.csv", "a.csv"):
        with pytest.raises(DatasetError, match="by hand"):
            import_wpd(export(tmp_path), into, **SLIP, file_name=name)
        assert snapshot(into) == before


def test_failed_write_leaves_no_trace(user_dataset, tmp_path, monkeypatch):
    before = snapshot(user_dataset)
    real_stage = atomic_io._stage

    def failing_stage(path, data):
        if path.name == "dataset.toml":
            raise OSError(28, "No space left on device")
        return real_stage(path, data)

    monkeypatch.setattr(atomic_io, "_stage", failing_stage)
    with pytest.raises(DatasetError, match="could not write the dataset: .*No space left"):
        import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="first.csv", force=True)
    assert snapshot(user_dataset) == before  # the staged CSV is removed, nothing replaced


def test_failed_write_removes_a_new_directory(tmp_path, monkeypatch):
    def failing_stage(path, data):
        raise OSError(13, "Permission denied")

    monkeypatch.setattr(atomic_io, "_stage", failing_stage)
    with pytest.raises(DatasetError, match="Permission denied"):
        import_wpd(export(tmp_path), tmp_path / "fresh", **SLIP)
    assert not (tmp_path / "fresh").exists()


def test_note_escaping_round_trips(tmp_path):
    note = 'quote " backslash \\ tab \t newline \n unicode µm ü \x01 end'
    into = tmp_path / "ds"
    import_wpd(export(tmp_path), into, **SLIP, note=note)
    assert load_dataset(into).curves[0].note == note


def test_float_values_round_trip_exactly(tmp_path):
    values = dict(k=1 / 3, M=0.1 + 0.2, V=113.33e-6, sigma=1e-300)
    into = tmp_path / "ds"
    import_wpd(export(tmp_path), into, **{**SLIP, **values})
    curve = load_dataset(into).curves[0]
    assert (curve.k, curve.M, curve.V) == (values["k"], values["M"], values["V"])
    assert curve.sigma == values["sigma"] * 1e-3


def test_import_changes_the_hash(user_dataset, tmp_path):
    before = dataset_hash(user_dataset)
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="second.csv")
    assert dataset_hash(user_dataset) != before


def test_new_files_get_the_usual_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        path = import_wpd(export(tmp_path), tmp_path / "ds", **SLIP)
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644  # not mkstemp's private 0o600
    assert (tmp_path / "ds" / "dataset.toml").stat().st_mode & 0o777 == 0o644


def test_crlf_manifest_stays_crlf(user_dataset, tmp_path):
    manifest = user_dataset / "dataset.toml"
    manifest.write_bytes(USER_MANIFEST.replace("\n", "\r\n").encode())
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="third.csv", force=True)
    import_wpd(export(tmp_path), user_dataset, **SLIP, file_name="fifth.csv")
    raw = manifest.read_bytes()
    assert raw.count(b"\n") == raw.count(b"\r\n")
    assert raw.count(b'file = "third.csv"') == 1
    assert [c.file for c in load_dataset(user_dataset).curves] == [
        "first.csv",
        "third.csv",
        "fifth.csv",
    ]
