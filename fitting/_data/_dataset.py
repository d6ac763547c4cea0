"""Loading measured (or digitised, or synthetic) curves: the dataset format.

A dataset is a directory with a ``dataset.toml`` manifest and two-column CSV files; the
format is specified in ``docs/dataset-format.md``. The loader validates everything it reads
and converts every curve to SI, so the fitting layer never sees a unit or a malformed file.
Errors are :class:`DatasetError` with one line that names the file, the line and what was
expected.
"""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import io
import logging
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path, PurePosixPath
from types import MappingProxyType
from typing import Any

import numpy as np

from ._units import (
    CURVE_KINDS,
    KINDS_WITH_UNORDERED_X,
    KINDS_WITHOUT_V,
    TIME,
    UNITS,
    units_of,
)

_log = logging.getLogger(__name__)

MANIFEST_NAME = "dataset.toml"
DEFAULT_G = 9.81  # m/s^2
MIN_POINTS = 3
# WebPlotDigitizer writes at most two header rows (dataset name, then column names).
MAX_HEADER_LINES = 2

_TOP_LEVEL_KEYS = ("title", "reference", "g", "curves", "provenance")
_CURVE_KEYS = (
    "file",
    "kind",
    "x_unit",
    "y_unit",
    "k",
    "M",
    "V",
    "sigma",
    "note",
    "status",
    "t_start",
    "t_end",
    "decimate",
    "provenance",
)
_STATUSES = ("ready", "pending")
_POSITIVE = {
    "k": "spring constant, N/m",
    "M": "plate mass, kg",
    "V": "drive speed, m/s",
}

_NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE
)
_CURVES_HEADER = re.compile(r"^[ \t]*\[\[[ \t]*curves[ \t]*\]\][ \t]*(?:#.*)?\r?$")
_ANY_TABLE_HEADER = re.compile(r"^[ \t]*\[\[?[ \t]*[A-Za-z0-9_.\"' \t-]+\]\]?[ \t]*(?:#.*)?\r?$")
_TOML_LINE = re.compile(r"at line (\d+)")


class DatasetError(ValueError):
    """A dataset, manifest entry or CSV file that cannot be used, said in one line.

    Attributes:
        file: the file at fault (as given or as found), or None.
        line: 1-based line in that file, or None when the fault is not on one line.
        reason: the message without the ``file:line:`` prefix.
    """

    def __init__(self, reason: str, *, file: str | Path | None = None, line: int | None = None):
        self.file = None if file is None else str(file)
        self.line = line
        self.reason = reason
        where = ""
        if self.file is not None:
            where = self.file if line is None else f"{self.file}:{line}"
            where += ": "
        super().__init__(where + reason)


def _frozen(value: Any) -> Any:
    """A read-only deep copy of a TOML value (tables become mappingproxies)."""
    if isinstance(value, Mapping):
        return MappingProxyType({key: _frozen(item) for key, item in value.items()})
    if isinstance(value, list | tuple):
        return tuple(_frozen(item) for item in value)
    return value


def _read_only_array(values: Any, name: str) -> np.ndarray:
    array = np.array(values, dtype=np.float64)  # a copy, so the caller's array stays its own
    if array.ndim != 1:
        raise ValueError(f"Curve.{name} must be one-dimensional, got shape {array.shape}")
    array.flags.writeable = False
    return array


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class Curve:
    """One measured curve, in SI units.

    ``x`` and ``y`` are read-only float64 arrays; what they hold depends on ``kind``
    (see ``CURVE_KINDS``): time in s, length in m, velocity in m/s, and the dimensionless
    ratios of ``force_series`` and ``friction_velocity`` as they are.

    Attributes:
        file: CSV file name, relative to the dataset directory.
        kind: one of ``CURVE_KINDS``.
        x, y: the data, SI.
        sigma: uncertainty of y, SI (same unit as y), or None when not stated.
        k: spring constant, N/m.
        M: plate (slider) mass, kg.
        V: drive speed, m/s; None for ``period_vs_V`` and ``amplitude_vs_V``.
        note: free text from the manifest, or None.
        x_unit, y_unit: the units the CSV was written in (the arrays are already SI).
        t_start, t_end: the window applied at load time, in s, or None.
        decimate: the stride applied at load time (1: every sample).
        provenance: the entry's optional ``provenance`` table, read-only.
    """

    file: str
    kind: str
    x: np.ndarray
    y: np.ndarray
    sigma: float | None
    k: float
    M: float
    V: float | None
    x_unit: str
    y_unit: str
    note: str | None = None
    t_start: float | None = None
    t_end: float | None = None
    decimate: int = 1
    provenance: Mapping[str, Any] = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self):
        if self.kind not in CURVE_KINDS:
            raise ValueError(
                f"Curve.kind must be one of {', '.join(CURVE_KINDS)}; got {self.kind!r}"
            )
        x = _read_only_array(self.x, "x")
        y = _read_only_array(self.y, "y")
        if x.shape != y.shape:
            raise ValueError(f"Curve.x and Curve.y differ in length: {x.size} vs {y.size}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "provenance", _frozen(self.provenance))
        for name, meaning in _POSITIVE.items():
            value = getattr(self, name)
            if value is None and name == "V" and self.kind in KINDS_WITHOUT_V:
                continue
            if value is None or not value > 0:
                raise ValueError(f"Curve.{name} ({meaning}) must be > 0; got {value!r}")
        if self.V is not None and self.kind in KINDS_WITHOUT_V:
            raise ValueError(f"Curve.V must be None for kind {self.kind!r} (x is the drive speed)")
        if self.sigma is not None and not self.sigma > 0:
            raise ValueError(f"Curve.sigma must be > 0 or None; got {self.sigma!r}")

    def __len__(self) -> int:
        return int(self.x.size)


@dataclasses.dataclass(frozen=True, eq=False, kw_only=True)
class Dataset:
    """A loaded dataset: its curves in manifest order, plus the entries skipped as pending.

    Attributes:
        path: the dataset directory.
        title, reference: from the manifest.
        curves: tuple of :class:`Curve`.
        skipped: tuple of ``(file, reason)`` for ``status = "pending"`` entries whose CSV
            does not exist yet.
        g: gravitational acceleration used for the force ratios, m/s^2.
        provenance: the manifest's optional top-level ``provenance`` table, read-only.
    """

    path: Path
    title: str
    reference: str
    curves: tuple[Curve, ...]
    skipped: tuple[tuple[str, str], ...] = ()
    g: float = DEFAULT_G
    provenance: Mapping[str, Any] = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    def curve(self, file: str) -> Curve:
        """The curve loaded from ``file`` (name as written in the manifest)."""
        for curve in self.curves:
            if curve.file == file:
                return curve
        names = ", ".join(c.file for c in self.curves) or "none"
        raise KeyError(f"no curve from {file!r} in {self.path}; loaded: {names}")

    def of_kind(self, kind: str) -> tuple[Curve, ...]:
        """The curves of one kind, in manifest order."""
        if kind not in CURVE_KINDS:
            raise ValueError(f"unknown curve kind {kind!r}; known: {', '.join(CURVE_KINDS)}")
        return tuple(c for c in self.curves if c.kind == kind)


# --------------------------------------------------------------------------------------
# CSV reading


def decode_csv(raw: bytes, name: str, *, gzipped: bool) -> str:
    """The text of a CSV file's bytes (gunzipped first when ``gzipped``)."""
    try:
        if gzipped:
            raw = gzip.decompress(raw)
    except (gzip.BadGzipFile, EOFError, OSError) as error:
        raise DatasetError(f"cannot decompress: {error}", file=name) from None
    try:
        # Normalised so that line numbers mean what an editor shows, whatever the line ends.
        return raw.decode("utf-8-sig").replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError as error:
        raise DatasetError(
            f"not UTF-8 text (byte {error.start}); save the export as plain UTF-8 CSV", file=name
        ) from None


def _content(raw_line: str) -> str:
    """A CSV line without its ``#`` comment and surrounding whitespace."""
    return raw_line.split("#", 1)[0].strip()


def _cells(content: str) -> list[str]:
    return [cell.strip() for cell in content.split(",")]


def _data_start(text: str, name: str) -> tuple[int, int]:
    """Offset and 1-based line number of the first data row, after comments and headers.

    A header row is one in which no cell is a number; at most ``MAX_HEADER_LINES`` of them
    may precede the data (WebPlotDigitizer writes none by default, sometimes one or two).
    """
    offset, line, headers = 0, 1, 0
    while offset < len(text):
        end = text.find("\n", offset)
        end = len(text) if end < 0 else end
        content = _content(text[offset:end])
        if content:
            cells = _cells(content)
            tokens = [t for t in re.split(r"[\s,;]+", content) if t]
            # A row of numbers with the wrong separator is data to complain about, not a header.
            if any(_NUMBER.fullmatch(c) for c in cells) or all(
                _NUMBER.fullmatch(t) for t in tokens
            ):
                return offset, line
            headers += 1
            if headers > MAX_HEADER_LINES:
                raise DatasetError(
                    f"expected numeric x,y rows, found text {content!r} "
                    f"(at most {MAX_HEADER_LINES} header lines may precede the data)",
                    file=name,
                    line=line,
                )
        offset, line = end + 1, line + 1
    raise DatasetError("no data rows (expected two comma-separated numbers x,y)", file=name)


def _scan(text: str, offset: int, first_line: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse the data rows line by line: slow, but it can say exactly what is wrong where.

    Returns the (n, 2) values and the 1-based line number of each row.
    """
    rows: list[tuple[float, float]] = []
    lines: list[int] = []
    for line, raw_line in enumerate(text[offset:].split("\n"), start=first_line):
        content = _content(raw_line)
        if not content:
            continue
        cells = _cells(content)
        if len(cells) != 2:
            raise DatasetError(
                f"expected 2 comma-separated columns (x, y), found {len(cells)} in {content!r} "
                "(separator: comma; decimal mark: point; one data set per file)",
                file=name,
                line=line,
            )
        for cell in cells:
            if not _NUMBER.fullmatch(cell):
                raise DatasetError(
                    f"non-numeric cell {cell!r} (expected a number such as 1.5e-3)",
                    file=name,
                    line=line,
                )
        x, y = float(cells[0]), float(cells[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise DatasetError(
                f"non-finite value in {content!r} (NaN and inf are not data)", file=name, line=line
            )
        rows.append((x, y))
        lines.append(line)
    return np.array(rows, dtype=np.float64).reshape(-1, 2), np.array(lines, dtype=np.int64)


class _Table:
    """The two columns of a CSV file, in the file's units, with line numbers on demand."""

    def __init__(self, text: str, name: str):
        self.name = name
        self._text = text
        self._offset, self._first_line = _data_start(self._text, name)
        self._lines: np.ndarray | None = None
        # numpy's C parser reads the 751k-row recordings in ~0.15 s, _scan in ~1.4 s. It
        # refuses a few valid files (blank lines holding spaces, indented comments); _scan
        # reads those and says precisely what is wrong with the invalid ones.
        try:
            values = np.loadtxt(
                io.StringIO(self._text[self._offset :]),
                delimiter=",",
                comments="#",
                ndmin=2,
                dtype=np.float64,
            )
        except Exception:
            values = None
        if values is None or values.shape[1] != 2 or not np.isfinite(values).all():
            values, self._lines = self._rescan()
        self.x = values[:, 0]
        self.y = values[:, 1]

    def _rescan(self) -> tuple[np.ndarray, np.ndarray]:
        return _scan(self._text, self._offset, self._first_line, self.name)

    def line_of(self, row: int) -> int:
        """The 1-based line number of data row ``row``."""
        if self._lines is None:
            _, self._lines = self._rescan()
        return int(self._lines[row])


def _read_checked_table(path: Path, name: str, kind: str) -> _Table:
    """Read a CSV file (``.gz``: gzipped) and check it for ``kind``."""
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise DatasetError(f"cannot read: {error}", file=name) from None
    return checked_table(decode_csv(raw, name, gzipped=path.suffix == ".gz"), name, kind)


def checked_table(text: str, name: str, kind: str) -> _Table:
    """Parse CSV text and check what the kind needs of its rows (count, order)."""
    table = _Table(text, name)
    if table.x.size < MIN_POINTS:
        raise DatasetError(
            f"only {table.x.size} data point(s); a curve needs at least {MIN_POINTS}", file=name
        )
    if kind not in KINDS_WITH_UNORDERED_X:
        steps = np.diff(table.x)
        bad = np.flatnonzero(~(steps > 0))
        if bad.size:
            row = int(bad[0]) + 1
            raise DatasetError(
                f"x is not strictly increasing: {float(table.x[row])!r} follows "
                f"{float(table.x[row - 1])!r} "
                f"(line {table.line_of(row - 1)}); kind {kind!r} needs increasing x "
                "(sort the points by x, e.g. in WebPlotDigitizer's 'View Data')",
                file=name,
                line=table.line_of(row),
            )
    return table


# --------------------------------------------------------------------------------------
# Manifest


def _resolve(path: str | Path) -> tuple[Path, Path]:
    """(dataset directory, manifest path) for a directory or a path to its dataset.toml."""
    path = Path(path)
    if path.is_dir():
        directory, manifest = path, path / MANIFEST_NAME
    elif path.suffix == ".toml":
        directory, manifest = path.parent, path
    else:
        raise DatasetError(
            f"not a dataset: expected a directory holding {MANIFEST_NAME}", file=path
        )
    if not manifest.is_file():
        raise DatasetError(
            f"no {MANIFEST_NAME} found (a dataset directory needs one)", file=manifest
        )
    return directory, manifest


def parse_toml(text: str, manifest: str | Path) -> dict[str, Any]:
    """Parse a manifest, turning the TOML parser's error into a DatasetError with its line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        match = _TOML_LINE.search(str(error))
        raise DatasetError(
            f"malformed TOML: {error}",
            file=manifest,
            line=int(match.group(1)) if match else None,
        ) from None


def _read_manifest(manifest: Path) -> tuple[str, dict[str, Any]]:
    try:
        text = manifest.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise DatasetError(f"not UTF-8 text (byte {error.start})", file=manifest) from None
    except OSError as error:
        raise DatasetError(f"cannot read: {error}", file=manifest) from None
    return text, parse_toml(text, manifest)


def curve_blocks(text: str) -> list[tuple[int, int]] | None:
    """0-based (first, last) line indices of each ``[[curves]]`` block of a manifest.

    A block runs from its header to its last key line; comments and blank lines after that
    belong to whatever follows. Returns None when the text has a form this line scanner
    does not follow (``curves`` written as an inline array, a header inside a multi-line
    string): the count of headers must match what TOML parses.
    """
    lines = text.split("\n")
    headers = [i for i, line in enumerate(lines) if _CURVES_HEADER.match(line)]
    try:
        parsed = tomllib.loads(text).get("curves", [])
    except tomllib.TOMLDecodeError:
        return None
    if not isinstance(parsed, list) or len(parsed) != len(headers):
        return None
    blocks = []
    for first in headers:
        last = first
        for i in range(first + 1, len(lines)):
            if _ANY_TABLE_HEADER.match(lines[i]):
                break
            content = lines[i].strip()
            if content and not content.startswith("#"):
                last = i
        blocks.append((first, last))
    return blocks


class _Locator:
    """Line numbers of manifest entries and keys, for error messages (best effort)."""

    def __init__(self, text: str, manifest: Path):
        self.manifest = manifest
        self._lines = text.split("\n")
        self._blocks = curve_blocks(text)

    def line(self, index: int | None = None, key: str | None = None) -> int | None:
        if index is None:
            if key is None:
                return None
            stop = len(self._lines) if not self._blocks else self._blocks[0][0]
            return self._find_key(key, 0, stop - 1)
        if self._blocks is None or index >= len(self._blocks):
            return None
        first, last = self._blocks[index]
        if key is not None:
            found = self._find_key(key, first, last)
            if found is not None:
                return found
        return first + 1

    def _find_key(self, key: str, first: int, last: int) -> int | None:
        pattern = re.compile(rf"^[ \t]*(?:{re.escape(key)}|\"{re.escape(key)}\")[ \t]*=")
        for i in range(first, min(last, len(self._lines) - 1) + 1):
            if pattern.match(self._lines[i]):
                return i + 1
        return None

    def error(self, reason: str, index: int | None = None, key: str | None = None):
        return DatasetError(reason, file=self.manifest, line=self.line(index, key))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclasses.dataclass(frozen=True)
class _Entry:
    """A validated ``[[curves]]`` entry, values still in the units written."""

    index: int
    file: str
    kind: str
    x_unit: str
    y_unit: str
    status: str
    k: float | None
    M: float | None
    V: float | None
    sigma: float | None
    note: str | None
    t_start: float | None
    t_end: float | None
    decimate: int
    provenance: Mapping[str, Any]

    @property
    def label(self) -> str:
        return f"curves[{self.index}] ({self.file})"


def _entry_label(index: int, entry: Mapping[str, Any]) -> str:
    file = entry.get("file")
    return f"curves[{index}]" + (f" ({file})" if isinstance(file, str) else "")


def validate_entry(
    entry: Mapping[str, Any],
    index: int,
    error: Callable[[str, str | None], DatasetError],
    *,
    require_values: bool,
) -> _Entry:
    """Check one ``[[curves]]`` entry on its own (not its CSV file).

    ``error(reason, key)`` makes the exception to raise, so the loader can point at the
    manifest line and the importer at its arguments. ``require_values`` is False for a
    pending entry whose file is missing: k, M and V may then still be unknown, but
    whatever is written must be valid.
    """

    def fail(reason: str, key: str | None = None) -> DatasetError:
        return error(reason, key)

    unknown = [key for key in entry if key not in _CURVE_KEYS]
    if unknown:
        raise fail(
            f"unknown key {unknown[0]!r}; allowed keys: {', '.join(_CURVE_KEYS)}", unknown[0]
        )

    def string(key: str, required: bool) -> str | None:
        value = entry.get(key)
        if value is None:
            if required:
                raise fail(f"missing required key {key!r}")
            return None
        if not isinstance(value, str) or (required and not value.strip()):
            raise fail(f"{key} must be a non-empty string, got {value!r}", key)
        return value

    file = string("file", True)
    if "\\" in file or PurePosixPath(file).is_absolute() or ".." in PurePosixPath(file).parts:
        raise fail(
            f"file must be a path inside the dataset directory (forward slashes), got {file!r}",
            "file",
        )
    status = string("status", False) or "ready"
    if status not in _STATUSES:
        raise fail(f"status must be one of {', '.join(_STATUSES)}; got {status!r}", "status")
    kind = string("kind", True)
    if kind not in CURVE_KINDS:
        raise fail(f"unknown kind {kind!r}; allowed kinds: {', '.join(CURVE_KINDS)}", "kind")
    spec = CURVE_KINDS[kind]
    units = {}
    for key, dimension in (("x_unit", spec.x_dimension), ("y_unit", spec.y_dimension)):
        unit = string(key, True)
        allowed = units_of(dimension)
        if unit not in UNITS:
            raise fail(
                f"unknown {key} {unit!r}; allowed for {kind} ({dimension}): {', '.join(allowed)}",
                key,
            )
        if UNITS[unit].dimension != dimension:
            raise fail(
                f"{key} {unit!r} is a {UNITS[unit].dimension} unit, but {kind} needs "
                f"{dimension}: one of {', '.join(allowed)}",
                key,
            )
        units[key] = unit

    def number(key: str, meaning: str) -> float | None:
        value = entry.get(key)
        if value is None:
            return None
        if not _is_number(value):
            raise fail(f"{key} ({meaning}) must be a number, got {value!r}", key)
        value = float(value)
        if not math.isfinite(value):
            raise fail(f"{key} ({meaning}) must be finite, got {value!r}", key)
        return value

    values = {}
    for key, meaning in _POSITIVE.items():
        values[key] = number(key, meaning)
    values["sigma"] = number("sigma", f"uncertainty of y, {units['y_unit']}")
    for key in ("k", "M", "V", "sigma"):
        if values[key] is not None and values[key] <= 0:
            raise fail(f"{key} must be > 0, got {entry[key]!r}", key)
    if kind in KINDS_WITHOUT_V and values["V"] is not None:
        raise fail(f"V must be omitted for kind {kind!r}: its x column is the drive speed", "V")
    if require_values:
        needed = ["k", "M"] + ([] if kind in KINDS_WITHOUT_V else ["V"])
        for key in needed:
            if values[key] is None:
                raise fail(f"missing required key {key!r} ({_POSITIVE[key]}) for kind {kind}")

    window = {}
    for key in ("t_start", "t_end"):
        window[key] = number(key, f"window bound, {units['x_unit']}")
        if window[key] is not None and spec.x_dimension != TIME:
            raise fail(f"{key} applies only to kinds whose x is time, not {kind}", key)
    if None not in window.values() and not window["t_start"] < window["t_end"]:
        raise fail(
            f"t_start ({window['t_start']!r}) must be less than t_end ({window['t_end']!r})",
            "t_start",
        )
    decimate = entry.get("decimate", 1)
    if not isinstance(decimate, int) or isinstance(decimate, bool) or decimate < 1:
        raise fail(f"decimate must be a positive integer, got {decimate!r}", "decimate")
    provenance = entry.get("provenance", {})
    if not isinstance(provenance, Mapping):
        raise fail(f"provenance must be a table, got {provenance!r}", "provenance")

    return _Entry(
        index=index,
        file=file,
        kind=kind,
        x_unit=units["x_unit"],
        y_unit=units["y_unit"],
        status=status,
        note=string("note", False),
        t_start=window["t_start"],
        t_end=window["t_end"],
        decimate=decimate,
        provenance=_frozen(provenance),
        **values,
    )


def curve_from_table(entry: _Entry, table: _Table) -> Curve:
    """Convert a checked table to SI and apply the entry's window and stride."""
    fx = UNITS[entry.x_unit].to_si
    fy = UNITS[entry.y_unit].to_si
    x, y = table.x * fx, table.y * fy
    t_start = None if entry.t_start is None else entry.t_start * fx
    t_end = None if entry.t_end is None else entry.t_end * fx
    if t_start is not None or t_end is not None:
        keep = np.ones(x.shape, dtype=bool)
        if t_start is not None:
            keep &= x >= t_start
        if t_end is not None:
            keep &= x <= t_end
        x, y = x[keep], y[keep]
    x, y = x[:: entry.decimate], y[:: entry.decimate]
    if x.size < MIN_POINTS:
        raise DatasetError(
            f"only {x.size} point(s) left after t_start/t_end/decimate "
            f"({entry.t_start!r}, {entry.t_end!r}, {entry.decimate}) {entry.x_unit}; "
            f"a curve needs at least {MIN_POINTS}",
            file=table.name,
        )
    return Curve(
        file=entry.file,
        kind=entry.kind,
        x=x,
        y=y,
        sigma=None if entry.sigma is None else entry.sigma * fy,
        k=entry.k,
        M=entry.M,
        V=entry.V,
        x_unit=entry.x_unit,
        y_unit=entry.y_unit,
        note=entry.note,
        t_start=t_start,
        t_end=t_end,
        decimate=entry.decimate,
        provenance=entry.provenance,
    )


def load_dataset(path: str | Path) -> Dataset:
    """Load and validate a dataset directory (or its ``dataset.toml``), converting to SI.

    Entries marked ``status = "pending"`` whose CSV does not exist yet are skipped and
    listed in ``Dataset.skipped``; any other problem raises :class:`DatasetError`.

    Args:
        path: the dataset directory, or the path of its ``dataset.toml``.

    Returns:
        A :class:`Dataset` whose curves hold SI arrays (see ``CURVE_KINDS`` for what x and
        y mean per kind).

    Example:
        >>> ds = load_dataset("data/colas2019")           # doctest: +SKIP
        >>> ds.curve("k168_V42.csv.gz").k                 # doctest: +SKIP
        168.0
    """
    directory, manifest = _resolve(path)
    text, data = _read_manifest(manifest)
    locate = _Locator(text, manifest)

    unknown = [key for key in data if key not in _TOP_LEVEL_KEYS]
    if unknown:
        raise locate.error(
            f"unknown top-level key {unknown[0]!r}; allowed: {', '.join(_TOP_LEVEL_KEYS)}",
            key=unknown[0],
        )
    strings = {}
    for key in ("title", "reference"):
        value = data.get(key)
        if not isinstance(value, str) or not value.strip():
            reason = (
                f"missing required top-level key {key!r}"
                if value is None
                else f"{key} must be a non-empty string, got {value!r}"
            )
            raise locate.error(reason, key=key)
        strings[key] = value
    g = data.get("g", DEFAULT_G)
    if not _is_number(g) or not math.isfinite(g) or g <= 0:
        raise locate.error(f"g (gravitational acceleration, m/s^2) must be > 0, got {g!r}", key="g")
    provenance = data.get("provenance", {})
    if not isinstance(provenance, Mapping):
        raise locate.error(f"provenance must be a table, got {provenance!r}", key="provenance")
    entries = data.get("curves")
    if entries is None:
        raise locate.error("no [[curves]] entries (a dataset needs at least one)")
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise locate.error(
            "curves must be an array of tables: write each as [[curves]]", key="curves"
        )

    curves: list[Curve] = []
    skipped: list[tuple[str, str]] = []
    seen: dict[str, int] = {}
    for index, raw in enumerate(entries):
        file = raw.get("file")
        csv_path = directory / file if isinstance(file, str) else None
        pending_missing = (
            raw.get("status") == "pending" and csv_path is not None and not csv_path.exists()
        )
        label = _entry_label(index, raw)
        entry = validate_entry(
            raw,
            index,
            lambda reason, key, label=label, index=index: locate.error(
                f"{label}: {reason}", index, key
            ),
            require_values=not pending_missing,
        )
        if entry.file in seen:
            raise locate.error(
                f"{entry.label}: file already listed in curves[{seen[entry.file]}]; "
                "each file may appear once",
                index,
                "file",
            )
        seen[entry.file] = index
        if pending_missing:
            reason = f'status = "pending": {entry.file} has not been digitised yet'
            if entry.note:
                reason += f" ({entry.note})"
            _log.info("%s: skipped %s", manifest, reason)
            skipped.append((entry.file, reason))
            continue
        if not csv_path.is_file():
            raise locate.error(
                f"{entry.label}: file {str(csv_path)!r} does not exist "
                '(mark the entry status = "pending" if it is still to be digitised)',
                index,
                "file",
            )
        table = _read_checked_table(csv_path, str(csv_path), entry.kind)
        curves.append(curve_from_table(entry, table))

    return Dataset(
        path=directory,
        title=strings["title"],
        reference=strings["reference"],
        curves=tuple(curves),
        skipped=tuple(skipped),
        g=float(g),
        provenance=_frozen(provenance),
    )


def dataset_hash(path: str | Path) -> str:
    """SHA-256 (hex) of a dataset's manifest and of every CSV file it lists that exists.

    Files are hashed as stored (gzip files compressed), in sorted order, each framed by
    its name and length, so the hash changes exactly when a byte the loader reads changes
    and not with the directory's other files (README, licence) or with file times.
    """
    directory, manifest = _resolve(path)
    manifest_bytes = manifest.read_bytes()
    _, data = _read_manifest(manifest)
    files = set()
    entries = data.get("curves", [])
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, Mapping) and isinstance(entry.get("file"), str):
            files.add(entry["file"])
    digest = hashlib.sha256(b"granfric-dataset-v1\0")
    parts = [(MANIFEST_NAME, manifest_bytes)]
    parts += [
        (name, (directory / name).read_bytes())
        for name in sorted(files)
        if (directory / name).is_file()
    ]
    for name, blob in parts:
        digest.update(name.encode("utf-8") + b"\0" + str(len(blob)).encode("ascii") + b"\0")
        digest.update(blob)
    return digest.hexdigest()


def read_xy(path: str | Path, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a two-column CSV as the loader does and check it for ``kind``; file units."""
    if kind not in CURVE_KINDS:
        raise DatasetError(f"unknown kind {kind!r}; allowed kinds: {', '.join(CURVE_KINDS)}")
    table = _read_checked_table(Path(path), str(path), kind)
    return table.x, table.y
