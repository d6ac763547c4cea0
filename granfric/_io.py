"""Atomic file output that never overwrites a user's file unless asked.

The one writer of the project: figures (``save_figure``), the command line's tables and
reports, and the dataset importer all write through :func:`atomic_write_files`. It lives in
the model package because ``granfric`` imports nothing from ``fitting``; it imports only the
standard library.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path


class OutputExistsError(FileExistsError):
    """The output file exists and overwriting it was not requested."""


def _new_file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _stage(path: Path, data: bytes) -> Path:
    """Write ``data`` to a synced temporary file beside ``path``; return the temporary path.

    The temporary file gets the mode ``path`` has (or a plain ``open()`` would give it):
    mkstemp alone would leave it owner-only.
    """
    mode = path.stat().st_mode & 0o777 if path.exists() else _new_file_mode()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, mode)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return Path(tmp)


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not possible on every platform; the replace itself is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_files(
    files: Sequence[tuple[str | Path, bytes]], *, force: bool = False
) -> list[Path]:
    """Write each ``(path, data)`` atomically, in order (temp file beside it, fsync, rename).

    Every file is staged (written and synced) before the first rename, so a failure while
    writing leaves every target as it was; a reader never sees half a file. Folders are
    created as needed.

    Args:
        files: (target path, bytes) pairs; renamed in this order (put a manifest last).
        force: overwrite targets that exist.

    Returns:
        The target paths.

    Raises:
        OutputExistsError: a target exists and ``force`` is false (nothing is written).
    """
    targets = [Path(path) for path, _ in files]
    existing = [str(p) for p in targets if p.exists()]
    if existing and not force:
        raise OutputExistsError(f"{', '.join(existing)} exists; pass --force to overwrite it")
    staged: list[tuple[Path, Path]] = []
    try:
        for target, (_, data) in zip(targets, files, strict=True):
            target.parent.mkdir(parents=True, exist_ok=True)
            staged.append((_stage(target, data), target))
        for tmp, target in staged:
            os.replace(tmp, target)
        for directory in dict.fromkeys(target.parent for target in targets):
            _fsync_directory(directory)
    finally:
        for tmp, _ in staged:
            with contextlib.suppress(OSError):
                tmp.unlink()
    return targets


def atomic_write_bytes(path: str | Path, data: bytes, *, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; see :func:`atomic_write_files`.

    Raises:
        OutputExistsError: ``path`` exists and ``force`` is false.
    """
    return atomic_write_files([(path, data)], force=force)[0]


def atomic_write_text(path: str | Path, text: str, *, force: bool = False) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"), force=force)
