"""An on-disk cache of compiled executables, shared by every granfric process of a user."""

from __future__ import annotations

import hashlib
import os
import uuid
import warnings
from pathlib import Path

import jax

#: Environment variable naming the cache directory (default: the user cache directory).
CACHE_DIR_ENV = "GRANFRIC_CACHE_DIR"
#: Environment variable that, set to 1/true/yes, turns the cache off.
NO_CACHE_ENV = "GRANFRIC_NO_CACHE"
#: Total size of the entries beyond which the least recently used ones are removed (bytes).
MAX_CACHE_BYTES = 1024**3

_MAGIC = b"granfric-xla-cache-1\n"
_SUFFIX = "-granfric"
#: Subdirectory of the cache directory holding serialized traced functions (``jax.export``).
EXPORT_SUBDIR = "exported"

_active_dir: Path | None = None  # the directory enable_compilation_cache installed, if any


def _digest(key: str, payload: bytes) -> bytes:
    return hashlib.sha256(key.encode() + b"\0" + payload).digest()


class _CheckedFileCache:
    """JAX's persistent-cache interface (``get``/``put``): one file per entry, named by its key,
    holding a SHA-256 of the key and the content, written to a temporary file and renamed.

    JAX's own file cache writes entries in place, so a reader can see a half-written file,
    and it cannot tell a damaged or misplaced entry from a good one: a well-formed
    executable under the wrong key was seen to crash the process. Here any entry that does
    not match its key and checksum is deleted and reported missing, so JAX compiles again
    and stores a good one; and concurrent writers each rename a complete file into place.
    """

    def __init__(self, path: Path):
        self.path = self._path = Path(path)
        self._puts = 0

    def _file(self, key: str) -> Path:
        return self.path / f"{key}{_SUFFIX}"

    def get(self, key: str) -> bytes | None:
        file = self._file(key)
        try:
            data = file.read_bytes()
        except OSError:
            return None
        head = len(_MAGIC) + 32
        payload = data[head:]
        if data[: len(_MAGIC)] != _MAGIC or data[len(_MAGIC) : head] != _digest(key, payload):
            file.unlink(missing_ok=True)
            return None
        try:
            os.utime(file)  # recently used: kept longest when the cache is pruned
        except OSError:
            pass
        return payload

    def put(self, key: str, value: bytes) -> None:
        file = self._file(key)
        if file.exists():
            return
        tmp = self.path / f".{key}.{os.getpid()}.{uuid.uuid4().hex}.tmp"
        try:
            tmp.write_bytes(_MAGIC + _digest(key, value) + value)
            os.replace(tmp, file)
        finally:
            tmp.unlink(missing_ok=True)
        self._puts += 1
        if self._puts % 32 == 1:  # the directory listing costs more than most entries
            self._prune()

    def _prune(self) -> None:
        entries = []
        for entry in self.path.glob(f"*{_SUFFIX}"):
            try:
                st = entry.stat()
            except OSError:
                continue
            entries.append((st.st_mtime, st.st_size, entry))
        total = sum(size for _, size, _ in entries)
        for _, size, entry in sorted(entries, key=lambda e: e[0]):
            if total <= MAX_CACHE_BYTES:
                break
            entry.unlink(missing_ok=True)
            total -= size


def _install(directory: Path) -> None:
    """Point JAX's persistent compilation cache at ``directory``, through the checked cache.

    JAX has no public hook for a cache implementation; where its private one is not what
    this expects, JAX's own file cache at the same directory is used.
    """
    from jax.experimental.compilation_cache import compilation_cache as public

    previous = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    try:
        from jax._src import compilation_cache as private

        with private._cache_initialized_mutex:
            private._cache = _CheckedFileCache(directory)
            private._cache_initialized = True
    except (ImportError, AttributeError):
        if previous is not None and Path(previous) != directory:
            public.reset_cache()  # JAX opens its cache once; let it reopen at the new place


def default_cache_dir() -> Path:
    """``$GRANFRIC_CACHE_DIR`` if set, else ``<user cache dir>/granfric/jax`` (platformdirs)."""
    explicit = os.environ.get(CACHE_DIR_ENV, "")
    if explicit:
        return Path(explicit).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("granfric")) / "jax"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep JAX's compiled executables on disk, so a later process loads instead of compiling.

    Sets JAX's persistent compilation cache (``jax_compilation_cache_dir``) for this
    process, with no minimum compile time, so every executable of a fit or sweep is stored.
    A warm cache removes XLA compilation (most of a ``granfric fit``'s start-up); tracing
    still happens. Importing granfric does not do this on its own; the ``granfric`` command
    line does it at start-up.

    Entries are keyed by the computation, JAX/XLA version, flags and devices, so an entry
    from other versions or settings is never used. Each entry carries a checksum of its key
    and content: a damaged, truncated or misplaced entry is deleted and compiled again.
    Processes running at once share the directory (each writes complete entries by
    renaming). Beyond ``MAX_CACHE_BYTES`` (1 GiB) the least recently used entries are
    removed. An executable that calls back to the host (e.g. an ``equinox`` runtime check
    left on) is never stored.

    Args:
        path: cache directory; default ``$GRANFRIC_CACHE_DIR``, else the platform's user
            cache directory (``platformdirs.user_cache_dir("granfric")``, subfolder ``jax``).

    Returns:
        The cache directory in use, or ``None`` when ``GRANFRIC_NO_CACHE=1`` is set or the
        directory cannot be created or written (a warning says so; nothing is cached).

    Example:
        >>> import granfric as gf
        >>> gf.enable_compilation_cache("/tmp/granfric-cache")  # doctest: +SKIP
        PosixPath('/tmp/granfric-cache')
    """
    if os.environ.get(NO_CACHE_ENV, "").strip().lower() in ("1", "true", "yes"):
        return None
    directory = Path(path).expanduser() if path is not None else default_cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        if not os.access(directory, os.W_OK | os.X_OK):
            raise PermissionError(f"not writable: {directory}")
    except OSError as exc:
        warnings.warn(
            f"compilation cache disabled: cannot use directory {str(directory)!r} ({exc})",
            stacklevel=2,
        )
        return None
    directory = directory.resolve()
    _install(directory)
    global _active_dir
    _active_dir = directory
    return directory


def active_cache_dir() -> Path | None:
    """The directory :func:`enable_compilation_cache` last installed, or None (cache off)."""
    return _active_dir
