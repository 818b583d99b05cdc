"""Recycled output buffers: the memory of results the caller has dropped, written over again.

On CPU a fresh output array above glibc's mmap threshold (at most 32 MiB; BigGuy positions at
L = 4 for 16 frames are 86 MB) is mapped anew on every call and page-faulted page by page on
first write: 39,000 faults (about 30 ms) per 16-frame BigGuy L = 4 evaluation, more than the
evaluation itself. GPU allocators pool device memory; a :class:`Pool` does the same for one
function's results.

A pool remembers the last few results it handed out. When a later call needs arrays of the same
key (shapes, dtypes) and the caller no longer holds any array of a remembered result (Python's
reference count shows only the pool's), those arrays are donated to the call, which writes its
result over them. An array the caller still holds is never reused. One viewed by NumPy or DLPack
without its ``jax.Array`` (an external reference) is safe too: XLA then declines the donation
and allocates afresh (checked in ``tests/test_buffers.py``).

Memory: a pool keeps at most ``depth`` results alive after the caller drops them (two: enough
for ``out = f(out_or_input)`` loops, where the previous result is still held during the call).
:func:`release` drops every pool's results.
"""

from __future__ import annotations

import sys
import threading
import weakref
from collections import deque

import jax

__all__ = ["Pool", "release"]

_POOLS: "weakref.WeakSet[Pool]" = weakref.WeakSet()


class Pool:
    """The last ``depth`` results of a function, for reuse once the caller has dropped them.

    Example:
        >>> import jax.numpy as jnp
        >>> pool = Pool()
        >>> pool.keep("k", (jnp.zeros(4),))
        >>> pool.take("k")[0].shape    # nobody else holds the array: it can be written over
        (4,)
        >>> pool.take("k") is None     # taken: the pool holds nothing for "k" any more
        True
    """

    def __init__(self, depth: int = 2):
        self.depth = int(depth)
        self._entries: deque = deque()
        self._lock = threading.Lock()
        _POOLS.add(self)

    def keep(self, key, arrays: tuple) -> None:
        """Remember the result ``arrays`` (a tuple of ``jax.Array``) under ``key``."""
        with self._lock:
            self._entries.append((key, tuple(arrays)))
            while len(self._entries) > self.depth:
                self._entries.popleft()

    def take(self, key) -> tuple | None:
        """Arrays of a remembered result under ``key`` that only the pool holds, or None.

        The arrays are forgotten by the pool: donate them (their values are stale)."""
        _collect_deferred()
        with self._lock:
            for i, (k, arrays) in enumerate(self._entries):
                if k == key and _unheld(arrays):
                    del self._entries[i]
                    return arrays
            # results deleted by a donation elsewhere can never be reused
            self._entries = deque(e for e in self._entries if not _deleted(e[1]))
            return None

    def clear(self) -> None:
        """Forget every remembered result (their memory is freed once unreferenced)."""
        with self._lock:
            self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


def _collect_deferred() -> None:
    """Let jaxlib drop the Python references it defers (a freed array placed zero-copy from a
    NumPy view keeps that view, and through it the viewed array, until jaxlib next collects
    them: a cut's prefix arrays keep their result's buffers counted as held otherwise). A
    private jaxlib function: without it, reuse is only less frequent."""
    try:
        from jax._src.lib import _jax
    except ImportError:  # pragma: no cover (other jaxlib layouts)
        return
    collect = getattr(_jax, "collect_garbage", None)
    if collect is not None:
        collect()


def _count(arrays: tuple, i: int) -> int:
    return sys.getrefcount(arrays[i])


#: What :func:`_count` gives for an object only a tuple holds (2 on CPython up to 3.13: the
#: tuple and getrefcount's argument; measured, since newer interpreters may borrow the
#: argument's reference).
_ALONE = _count((object(),), 0)


def _unheld(arrays: tuple) -> bool:
    return all(_count(arrays, i) == _ALONE and not arrays[i].is_deleted()
               for i in range(len(arrays)))


def _deleted(arrays: tuple) -> bool:
    return any(isinstance(a, jax.Array) and a.is_deleted() for a in arrays)


def release() -> None:
    """Drop the results every :class:`Pool` keeps (e.g. after an animation loop, to free memory)."""
    for pool in list(_POOLS):
        pool.clear()
