"""Opt-in persistent compilation cache: compiled XLA programs kept on disk between processes.

A first call of a jitted jaxrtg function compiles its program (seconds on a CPU; see each
room's benchmark for the figures). With the cache on, a later process that calls the same
function with the same shapes reads the program back instead of compiling it. The cache is off
unless asked for, because it writes to disk and because several processes writing one folder
at once is where JAX's cache code has failed here (a crash inside a cache write in a parallel
test run): give each concurrent process its own folder.

Two ways to turn it on, before the first compile:

- ``JAXRTG_COMPILATION_CACHE=/path/to/folder`` in the environment (read when ``jaxrtg`` is
  imported, so it serves the ``jaxrtg`` command too);
- ``jaxrtg.enable_compilation_cache("/path/to/folder")`` in a program.
"""

from __future__ import annotations

import os
from pathlib import Path

from jaxrtg.errors import InputError

__all__ = ["enable_compilation_cache", "ENV"]

#: The environment variable that turns the cache on at import.
ENV = "JAXRTG_COMPILATION_CACHE"


def enable_compilation_cache(path, *, min_compile_seconds: float = 0.0) -> Path:
    """Keep compiled programs in the folder ``path`` (created if missing) for later processes.

    Args:
        path: a folder; one per concurrently running process.
        min_compile_seconds: programs that compile faster than this are not stored.

    Returns:
        The folder, resolved.

    Raises:
        InputError: ``path`` exists and is not a folder, or cannot be created.
    """
    import jax

    folder = Path(path).expanduser().resolve()
    if folder.exists() and not folder.is_dir():
        raise InputError(f"compilation cache {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"compilation cache {folder}: cannot create it ({e.strerror})") from None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_seconds))
    return folder


def enable_from_environment() -> Path | None:
    """Turn the cache on when :data:`ENV` names a folder; None when it is unset or empty."""
    path = os.environ.get(ENV, "").strip()
    return enable_compilation_cache(path) if path else None
