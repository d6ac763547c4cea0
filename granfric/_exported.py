"""Traced functions kept on disk (``jax.export``), so a later process neither traces nor compiles.

JAX's compilation cache (``_cache.py``) removes XLA compilation from a warm start, but a
process still traces its functions before it can look an executable up, and tracing a fit's
residual-and-Jacobian function through the event-driven solver takes seconds. Here a function
is traced once, exported (``jax.export.export``: its StableHLO, input and output trees) and
the serialized export stored beside the compilation cache; a later process deserializes it and
calls it, and the compilation cache supplies the executable.

An entry is found by a key that the caller builds from everything its traced program
depends on (data, shapes, settings), to which this module adds the source of granfric and
fitting, the versions of the JAX stack and the JAX settings that change a trace. An entry
that fails its checksum, does not deserialize, or expects other inputs is deleted and the
function traced again; concurrent writers each rename a complete file into place. Within a
process, a program loaded or exported once is returned again for the same key and inputs
(``_LOADED``), as jit keeps its traces: not read and lowered anew for every caller.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import os
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import numpy as np

from . import _cache
from ._compile import jit

_FORMAT = "granfric-export-1"
_PACKAGES = ("granfric", "fitting")
_STACK = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax", "numpy")

#: The programs this process has loaded or exported, by cache directory and entry, with
#: their exports (most recently used last, at most ``_LOADED_MAX``).
_LOADED: collections.OrderedDict = collections.OrderedDict()
_LOADED_MAX = 32
_LOADED_LOCK = threading.Lock()


@functools.cache
def _environment_digest() -> str:
    """SHA-256 of what changes a trace besides the caller's key: the package sources, the
    versions of the JAX stack, float64, the backend and equinox's check mode."""
    from importlib import metadata

    import equinox._errors as eqx_errors

    digest = hashlib.sha256(_FORMAT.encode() + b"\0")
    root = Path(__file__).resolve().parents[1]
    for package in _PACKAGES:
        for file in sorted((root / package).rglob("*.py")):
            digest.update(str(file.relative_to(root)).encode() + b"\0" + file.read_bytes())
    for name in _STACK:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "absent"
        digest.update(f"{name}={version}\0".encode())
    device = jax.devices()[0]
    settings = (
        jax.config.jax_enable_x64,
        device.platform,
        getattr(device, "device_kind", ""),
        getattr(eqx_errors, "EQX_ON_ERROR", None),
    )
    digest.update(repr(settings).encode())
    return digest.hexdigest()


def _matches(exported, args) -> bool:
    """Whether ``exported`` takes exactly ``args``' tree, shapes and dtypes."""
    leaves, tree = jax.tree.flatten((tuple(args), {}))
    if exported.in_tree != tree or len(exported.in_avals) != len(leaves):
        return False
    for aval, leaf in zip(exported.in_avals, leaves, strict=True):
        leaf = leaf if hasattr(leaf, "dtype") else np.asarray(leaf)
        if tuple(aval.shape) != tuple(leaf.shape) or aval.dtype != leaf.dtype:
            return False
    return True


def exported_jit(fn: Callable, args: Sequence, key: str, name: str = "fn") -> Callable:
    """``jax.jit(fn)``, traced once per key and kept on disk while the cache is on.

    Args:
        fn: the function; ``fn(*args)`` must be traceable and depend on nothing that
            ``key`` does not name (apart from the granfric/fitting source and the JAX
            stack, which are added here).
        args: example arguments: the exported function accepts exactly their shapes and
            dtypes (call it with others and it raises).
        key: the caller's description of the traced program (data digest, settings).
        name: shown in the entry's file name.

    Returns:
        A jitted callable with ``fn``'s signature for ``args``' shapes: the deserialized
        export when the cache (:func:`granfric.enable_compilation_cache`) is on, else
        ``jax.jit(fn)`` (the cache off: nothing is written); either through
        ``granfric._compile.jit``, compiled with granfric's options where it is called on
        its own.
    """
    directory = _cache.active_cache_dir()
    if directory is None:
        return jit(fn)
    store = _cache._CheckedFileCache(directory / _cache.EXPORT_SUBDIR)
    entry = name + "-" + hashlib.sha256(f"{_environment_digest()}\0{key}".encode()).hexdigest()
    loaded = (str(directory), entry)
    with _LOADED_LOCK:
        hit = _LOADED.get(loaded)
        if hit is not None and _matches(hit[0], args):
            _LOADED.move_to_end(loaded)
            return hit[1]
    blob = store.get(entry)
    if blob is not None:
        try:
            exported = jax.export.deserialize(bytearray(blob))
            if _matches(exported, args):
                return _keep(loaded, exported)
        except Exception:  # noqa: BLE001 - any unreadable entry is traced again
            pass
        store._file(entry).unlink(missing_ok=True)

    # The LAPACK kernels that lineax's solves lower to have no cross-version guarantee;
    # none is needed, since an entry is read only by the exact jaxlib that wrote it (the
    # key holds its version). "ALL" is jax.export's name for every target.
    def export():
        return jax.export.export(
            jax.jit(fn), disabled_checks=[jax.export.DisabledSafetyCheck.custom_call("ALL")]
        )(*args)

    try:
        exported = export()
    except NotImplementedError:
        # A host callback in the program: JAX reuses what it traced earlier in this process
        # (e.g. a solver's derivative taken outside granfric._checks.status_reported_checks,
        # with its runtime checks on). Trace afresh; if that still holds one, do not serialize.
        jax.clear_caches()
        try:
            exported = export()
        except NotImplementedError:
            return jit(fn)
    try:
        blob = bytes(exported.serialize())  # needs the flatbuffers package
        store.path.mkdir(parents=True, exist_ok=True)
        store.put(entry, blob)
    except (ImportError, OSError):
        pass  # an unwritable cache costs a trace next time, nothing else
    return _keep(loaded, exported)


def _keep(loaded, exported) -> Callable:
    """``exported``'s jitted call, kept in ``_LOADED`` under ``loaded``."""
    program = jit(exported.call)
    with _LOADED_LOCK:
        _LOADED[loaded] = (exported, program)
        _LOADED.move_to_end(loaded)
        while len(_LOADED) > _LOADED_MAX:
            _LOADED.popitem(last=False)
    return program


def export_entries(directory: str | os.PathLike) -> list[Path]:
    """The serialized functions stored under a cache directory (for tests and benchmarks)."""
    return sorted((Path(directory) / _cache.EXPORT_SUBDIR).glob("*-granfric"))
