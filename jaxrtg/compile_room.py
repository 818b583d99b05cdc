"""Room for compiled code in a long-running process (any room may use it).

XLA:CPU (jax 0.10.2) maps every compiled kernel into memory mappings of its own: one lod update
executable takes ~1900 of them, a cut ~750. Linux caps the mappings of a process
(``vm.max_map_count``, 65530 by default), and a process that reaches the cap aborts inside its
next compile ("LLVM compilation error: Cannot allocate memory"). Jitted functions compile one
executable per configuration and keep them all, so a process that visits many configurations
(a test suite, a sweep over capacities and view counts) would crash.

:class:`CompileRoom` watches jitted functions: after a call that compiled, when the process
holds more than :data:`FRACTION` of the cap, it clears those functions' caches (their
executables are freed; a later call with an old configuration compiles again). A room makes one
for its large programs and calls :meth:`~CompileRoom.after_call` after each call
(``jaxrtg.lod.resources.ROOM`` watches the cut and the update). :func:`map_count` and
:func:`map_limit` read the process's mappings and their cap (a test suite can clear caches by
them too).

Example:
    >>> import jax, jax.numpy as jnp
    >>> f = jax.jit(lambda x: x + 1)
    >>> room = CompileRoom(f)
    >>> _ = f(jnp.zeros(2)); room.after_call()   # compiled: the mappings are read once
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CompileRoom", "map_count", "map_limit"]

#: Share of ``vm.max_map_count`` above which the watched functions' executables are dropped.
FRACTION = 0.5


def map_limit() -> int | None:
    """The process's cap on memory mappings, None where unknown (not Linux)."""
    try:
        return int(Path("/proc/sys/vm/max_map_count").read_text())
    except (OSError, ValueError):
        return None


def map_count() -> int:
    """The process's memory mappings now (0 where unknown)."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


class CompileRoom:
    """Clears the caches of ``functions`` (jitted) when compiled code crowds the process.

    Call :meth:`after_call` after calling any of them; it reads the mappings only when one of
    their caches grew since the last check (a compile), so steady calls cost a few
    attribute reads."""

    def __init__(self, *functions, limit: int | None = None):
        self.functions = functions
        self.limit = map_limit() if limit is None else limit
        self.cleared = 0  # times the caches were cleared
        self._sizes = self._cache_sizes()

    def watch(self, function) -> None:
        """Watch one more jitted function."""
        self.functions += (function,)
        self._sizes = self._cache_sizes()

    def _cache_sizes(self) -> tuple:
        return tuple(f._cache_size() for f in self.functions)

    def after_call(self) -> None:
        sizes = self._cache_sizes()
        if sizes == self._sizes:
            return
        if self.limit and map_count() > FRACTION * self.limit:
            for f in self.functions:
                f.clear_cache()
            self.cleared += 1
            sizes = self._cache_sizes()
        self._sizes = sizes
