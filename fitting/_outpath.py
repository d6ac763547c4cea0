"""One check of a command's output path, made before any work is done."""

from __future__ import annotations

import os
from pathlib import Path

from .cli import UsageError


def check_output_path(
    path: str | Path, *, force: bool, prog: str, folder: bool = False, empty: bool = False
) -> Path:
    """Refuse an output path that cannot or must not be written, on one line (exit 2).

    Args:
        path: the output file (or, with ``folder``, the output folder).
        force: whether the user passed --force (an existing file, or a non-empty folder
            when ``empty``, may then be replaced).
        prog: the command's name for the message, e.g. ``"granfric simulate"``.
        folder: ``path`` is a folder the command writes files into.
        empty: with ``folder``: an existing non-empty folder needs --force.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        UsageError: ``path`` (or a folder above it) is a file where a folder is needed, is a
            folder where a file is needed, exists without --force, or the nearest existing
            folder above it is not writable.
    """
    path = Path(path)

    def fail(why: str):
        raise UsageError(f"{prog}: error: cannot write {path}: {why}")

    if path.exists() or path.is_symlink():
        if folder and not path.is_dir():
            fail("it exists and is not a folder")
        if not folder and path.is_dir():
            fail("it is a folder; expected a file name")
        if not force and (not folder or (empty and any(path.iterdir()))):
            what = "exists and is not empty" if folder else "exists"
            fail(f"it {what}; pass --force to overwrite it")
    parent = path if folder and path.is_dir() else path.parent
    while not parent.exists():
        if parent.is_symlink():
            fail(f"{parent} is a broken link")
        parent = parent.parent
    if not parent.is_dir():
        fail(f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        fail(f"folder {parent} is not writable")
    return path
