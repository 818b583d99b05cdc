"""What the lod programs keep between calls: scratch buffers and room for compiled code.

- :data:`SCRATCH`, an :class:`Arena` of scratch buffers: the cut's pass workspaces, the
  update's temporaries, a multi-device cut's per-device outputs, an amortized update's subset
  buffers. None of them is ever seen by a caller: a call takes a set, donates it to its jit
  program, which hands it back as an output, and gives it back. Fresh CPU buffers above glibc's
  mmap threshold (at most 32 MiB) are page-faulted page by page on every call, which costs more
  than the work on small frames; GPU allocators pool memory themselves.
- :data:`ROOM`, a :class:`~jaxrtg.compile_room.CompileRoom` watching the cut's and the
  update's jit programs (an update executable holds ~1900 memory mappings on XLA:CPU).

The buffers a caller sees (a cut's lists) are owned by the cut itself (see
:mod:`jaxrtg.lod.state`), never by the arena.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from jaxrtg.compile_room import CompileRoom

__all__ = ["Arena", "ROOM", "SCRATCH"]


class Arena:
    """Free scratch buffers by key (a key names their shapes: a config, a device), at most
    ``limit`` sets (the least recently given back are dropped first).

    Example:
        >>> import jax.numpy as jnp
        >>> arena = Arena()
        >>> ws = arena.take("k", lambda: jnp.zeros(4))   # made: nothing free under "k"
        >>> arena.give("k", ws)                           # (after the call that donated it)
        >>> arena.take("k", lambda: None) is ws
        True
    """

    def __init__(self, limit: int = 8):
        self.limit = int(limit)
        self._free: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def take(self, key, make):
        """A free set under ``key`` (forgotten by the arena: donate it), else ``make()``."""
        with self._lock:
            sets = self._free.get(key)
            if sets:
                bufs = sets.pop()
                if not sets:
                    del self._free[key]
                return bufs
        return make()

    def give(self, key, buffers) -> None:
        """Hand ``buffers`` (a pytree of arrays nobody else uses) back under ``key``."""
        with self._lock:
            self._free.setdefault(key, []).append(buffers)
            self._free.move_to_end(key)
            while sum(len(s) for s in self._free.values()) > self.limit:
                oldest = next(iter(self._free))
                self._free[oldest].pop(0)
                if not self._free[oldest]:
                    del self._free[oldest]

    def clear(self) -> None:
        """Drop every free set (their memory is freed once unreferenced)."""
        with self._lock:
            self._free.clear()

    def __len__(self) -> int:
        return sum(len(s) for s in self._free.values())


#: Scratch buffers of the lod programs.
SCRATCH = Arena()

#: The cut's and the update's executables, dropped when compiled code crowds the process.
ROOM = CompileRoom()
