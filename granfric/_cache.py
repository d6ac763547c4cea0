"""An on-disk cache of compiled executables, shared by every granfric process of a user."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import jax

#: Environment variable naming the cache directory (default: the user cache directory).
CACHE_DIR_ENV = "GRANFRIC_CACHE_DIR"
#: Environment variable that, set to 1/true/yes, turns the cache off.
NO_CACHE_ENV = "GRANFRIC_NO_CACHE"
#: Size the cache may grow to before the least recently used entries are evicted (bytes);
#: used where the ``filelock`` package is installed (JAX needs it to evict and to lock).
MAX_CACHE_BYTES = 2 * 1024**3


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

    Entries are keyed by the computation, JAX/XLA version, flags and devices, so a stale
    entry is never used. A corrupt entry (a truncated or damaged file) fails JAX's read,
    which warns and compiles again; processes running at once share the directory (each
    entry is written once, by whichever process finishes compiling first). An executable
    that calls back to the host (e.g. an ``equinox`` runtime error check) is never stored.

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
    from jax.experimental.compilation_cache import compilation_cache as _jax_cache

    previous = jax.config.jax_compilation_cache_dir
    if previous is not None and Path(previous) != directory:
        _jax_cache.reset_cache()  # JAX opens its cache once; let it reopen at the new place
    try:
        import filelock  # noqa: F401  (JAX locks and evicts entries only with filelock)

        jax.config.update("jax_compilation_cache_max_size", MAX_CACHE_BYTES)
    except ImportError:
        pass
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    return directory
