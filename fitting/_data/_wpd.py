"""Importing a WebPlotDigitizer export into a dataset (``granfric data import-wpd``).

The importer is the one place that writes datasets, so it is careful: it validates the
export with the loader's own reader and the entry with the loader's own checks before it
touches anything, it never rewrites the manifest through a TOML writer (that would drop
the user's comments) but appends or splices text, it re-parses the new manifest to prove
that only the intended entry changed, and it writes both files atomically.
"""

from __future__ import annotations

import contextlib
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ._dataset import (
    MANIFEST_NAME,
    DatasetError,
    checked_table,
    curve_blocks,
    decode_csv,
    parse_toml,
    validate_entry,
)
from ._units import KINDS_WITHOUT_V

_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")

NEW_MANIFEST = """\
# Dataset manifest: see docs/dataset-format.md.
title = "TODO: describe this dataset"
reference = "TODO: cite the publication and figure the curves were digitised from"
"""


def _toml_string(text: str) -> str:
    """A TOML basic string for ``text``."""
    escapes = {
        '"': '\\"',
        "\\": "\\\\",
        "\b": "\\b",
        "\t": "\\t",
        "\n": "\\n",
        "\f": "\\f",
        "\r": "\\r",
    }
    out = []
    for char in text:
        if char in escapes:
            out.append(escapes[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            out.append(f"\\u{ord(char):04x}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return _toml_string(value)
    return repr(float(value))  # shortest repr round-trips exactly through TOML


def _entry_lines(entry: Mapping[str, Any]) -> list[str]:
    return [f"{key} = {_toml_value(value)}" for key, value in entry.items()]


def _default_file_name(kind: str, k: float, V: float | None, gzipped: bool) -> str:
    name = f"{kind}_k{float(k):g}"
    if V is not None and kind not in KINDS_WITHOUT_V:
        name += f"_V{float(V) * 1e6:g}um"
    return name.replace("+", "") + (".csv.gz" if gzipped else ".csv")


def _spliced(text: str, block: tuple[int, int], new_lines: list[str]) -> str:
    """``text`` with one ``[[curves]]`` block replaced, keeping its header and comments."""
    lines = text.split("\n")  # a CRLF manifest keeps its "\r"s on the old lines
    first, last = block
    comments = [line for line in lines[first + 1 : last + 1] if line.strip().startswith("#")]
    end = "\r" if lines[first].endswith("\r") else ""
    new_lines = [line + end for line in new_lines]
    return "\n".join(lines[: first + 1] + comments + new_lines + lines[last + 1 :])


def import_wpd(
    export_csv: str | Path,
    into: str | Path,
    kind: str,
    x_unit: str,
    y_unit: str,
    k: float,
    M: float,
    V: float | None = None,
    sigma: float | None = None,
    note: str | None = None,
    force: bool = False,
    file_name: str | None = None,
) -> Path:
    """Copy a WebPlotDigitizer CSV export into a dataset and add its ``[[curves]]`` entry.

    The export is copied byte for byte; the dataset directory and a minimal
    ``dataset.toml`` (placeholder title and reference) are created when missing. An entry
    already listing ``file_name`` (typically a ``status = "pending"`` placeholder) is
    replaced in place: its header and comment lines are kept, its note too when ``note``
    is None; everything else in the manifest is left byte for byte as it was. Nothing is
    written unless the export and the entry are valid.

    Args:
        export_csv: the CSV that WebPlotDigitizer exported (x,y rows, optional header).
        into: the dataset directory.
        kind: one of ``CURVE_KINDS``.
        x_unit, y_unit: units of the export's columns (see ``UNITS``).
        k: spring constant, N/m.  M: plate mass, kg.
        V: drive speed, m/s; required except for ``period_vs_V`` and ``amplitude_vs_V``.
        sigma: uncertainty of y, in ``y_unit``, or None.
        note: free text for the entry (say which figure and which symbols).
        force: replace a CSV of the same name already in the dataset.
        file_name: name of the copy in the dataset; default ``<kind>_k<k>[_V<V in um/s>um].csv``.

    Returns:
        The path of the copied CSV inside the dataset.

    Raises:
        DatasetError: with a one-line message, for an invalid export or argument, an
            existing file without ``force``, or a manifest that cannot be edited safely.
    """
    export = Path(export_csv)
    into = Path(into)
    if not export.is_file():
        raise DatasetError("WebPlotDigitizer export not found", file=export)
    gzipped = export.suffix == ".gz"

    def checked_entry(file: str, index: int, note: str | None) -> dict[str, Any]:
        entry: dict[str, Any] = {"file": file, "kind": kind, "x_unit": x_unit, "y_unit": y_unit}
        for key, value in (("k", k), ("M", M), ("V", V), ("sigma", sigma), ("note", note)):
            if value is not None:
                entry[key] = value
        validate_entry(
            entry,
            index,
            lambda reason, key: DatasetError(f"import-wpd: {reason}"),
            require_values=True,
        )
        return {
            key: value if isinstance(value, str) else float(value) for key, value in entry.items()
        }

    suffix = ".csv.gz" if gzipped else ".csv"

    def check_name(name: str) -> None:
        if not _SAFE_NAME.fullmatch(name) or not name.endswith(suffix):
            raise DatasetError(
                f"import-wpd: file_name must be a plain name ending in {suffix} "
                f"(letters, digits, '.', '_', '+', '-'), got {name!r}"
            )

    if file_name is not None:
        check_name(file_name)
    checked_entry(file_name or "unnamed" + suffix, 0, note)  # the arguments, before any I/O
    if file_name is None:
        file_name = _default_file_name(kind, k, V, gzipped)
        check_name(file_name)
    if into.exists() and not into.is_dir():
        raise DatasetError("import-wpd: not a directory (give the dataset directory)", file=into)

    manifest = into / MANIFEST_NAME
    text = None
    if manifest.is_file():
        try:
            text = manifest.read_bytes().decode("utf-8")
        except UnicodeDecodeError as error:
            raise DatasetError(f"not UTF-8 text (byte {error.start})", file=manifest) from None
    data = parse_toml(text, manifest) if text is not None else {}
    old_entries = data.get("curves", [])
    if not isinstance(old_entries, list) or not all(isinstance(e, Mapping) for e in old_entries):
        raise DatasetError(
            "curves must be an array of tables ([[curves]]) for the importer to add to it",
            file=manifest,
        )
    matches = [i for i, e in enumerate(old_entries) if e.get("file") == file_name]
    if len(matches) > 1:
        raise DatasetError(
            f"{file_name} is listed {len(matches)} times (curves{matches}); fix the manifest",
            file=manifest,
        )
    replaced = matches[0] if matches else None
    if note is None and replaced is not None:
        note = old_entries[replaced].get("note")
    entry = checked_entry(file_name, len(old_entries) if replaced is None else replaced, note)

    raw = export.read_bytes()
    checked_table(decode_csv(raw, str(export), gzipped=gzipped), str(export), kind)

    target = into / file_name
    if target.is_dir():
        raise DatasetError("a directory of that name is in the way", file=target)
    if target.exists() and not force:
        raise DatasetError(
            "already exists in the dataset; pass force=True (--force) to replace it",
            file=target,
        )

    new_lines = _entry_lines(entry)
    if text is None:
        new_text = NEW_MANIFEST + "\n[[curves]]\n" + "\n".join(new_lines) + "\n"
    elif replaced is None:
        newline = "\r\n" if "\r\n" in text else "\n"
        block = "\n[[curves]]\n" + "\n".join(new_lines) + "\n"
        new_text = text + ("" if text.endswith("\n") or not text else newline)
        new_text += block.replace("\n", newline)
    else:
        blocks = curve_blocks(text)
        if blocks is None:
            raise DatasetError(
                f"cannot find the [[curves]] block of {file_name} to update (is curves an "
                "inline array?); edit the manifest by hand",
                file=manifest,
            )
        new_text = _spliced(text, blocks[replaced], new_lines)

    expected = dict(data)
    curves = [dict(e) for e in old_entries]
    if replaced is None:
        curves.append(entry)
    else:
        curves[replaced] = entry
    expected["curves"] = curves
    if text is None:
        expected.update(tomllib.loads(NEW_MANIFEST))
    try:
        parsed = tomllib.loads(new_text)
    except tomllib.TOMLDecodeError as error:
        raise DatasetError(
            f"appending a [[curves]] entry would make the manifest invalid TOML ({error}); "
            "is curves an inline array? edit the manifest by hand",
            file=manifest,
        ) from None
    if parsed != expected:
        raise DatasetError(
            "the manifest's layout defeats a safe text edit (the result would change other "
            "entries); add the entry by hand",
            file=manifest,
        )

    created = not into.exists()
    into.mkdir(parents=True, exist_ok=True)
    try:
        # The model package holds the project's one atomic writer; importing it loads JAX,
        # so it is imported here, where a dataset is written, not where one is read.
        from granfric._io import atomic_write_files

        atomic_write_files(
            [(into / file_name, raw), (into / MANIFEST_NAME, new_text.encode("utf-8"))],
            force=True,
        )
    except OSError as error:
        if created:
            with contextlib.suppress(OSError):
                into.rmdir()
        raise DatasetError(f"import-wpd: could not write the dataset: {error}", file=into) from None
    return target
