"""What ``cut`` and ``update`` return: :class:`Cut`, its :class:`Pairs` and its typed state.

All three are frozen dataclasses registered as pytrees (``jax.tree.map`` reaches every array;
the static parts are pytree metadata). Nothing is written into them after construction.

Ownership: a cut's pairs are prefixes of capacity-sized buffers (:class:`Lists`) that its
:class:`CutState` owns, together with a spare set, the buffers of the result it consumed.
``update(tree, previous, views)`` reads ``previous``'s lists and writes the new cut over its
spare buffers (donated), and the new cut owns ``previous``'s lists as its spare: in a frame loop
``c = update(tree, c, views)`` two sets of buffers alternate and no frame allocates. That
consumes ``previous``: its state must not be passed to ``update`` (or ``cut(out=...)``) again
(doing so raises :class:`~jaxrtg.InputError` once its buffers were donated). Its pairs stay
readable while they are held: XLA never writes over memory that an array still views.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import numpy as np

from jaxrtg.lod.engine import Config
from jaxrtg.lod.tree import TreeFingerprint

__all__ = ["Cut", "CutState", "Lists", "Pairs", "no_buffers"]


@jax.tree_util.register_dataclass
@dataclass(frozen=True, eq=False)
class Pairs:
    """(view, node) pairs sorted by view: ``view``, ``node`` (P,) int32, ``offsets`` (K+1,)
    int32, ``count`` (K,) int32; the pairs of view k are ``node[offsets[k]:offsets[k+1]]``."""

    view: jax.Array
    node: jax.Array
    offsets: jax.Array
    count: jax.Array

    def __len__(self) -> int:
        return int(self.view.shape[0])


class Lists(NamedTuple):
    """Capacity-sized buffers of a result's two lists (a pytree): emitted ``view``, ``node``
    (E,) int32, culled markers ``culled_view``, ``culled_node`` (Cc,) int32, and the items'
    certificates ``margin`` (E,), ``culled_margin`` (Cc,) in the tree's float dtype (scene
    units). Every result has all six (a cut's margins are not computed: its state says so,
    :attr:`CutState.has_margins`), so every state has one pytree structure and the update
    program compiles once. Rows past a result's counts are garbage.

    :func:`no_buffers` is the spare of a state that has none yet (six empty NumPy arrays)."""

    view: jax.Array
    node: jax.Array
    culled_view: jax.Array
    culled_node: jax.Array
    margin: jax.Array
    culled_margin: jax.Array

    def matches(self, cfg: Config) -> bool:
        """Whether the buffers have the shapes of ``cfg``'s lists."""
        return (self.view.shape[0] == cfg.emit_capacity
                and self.culled_view.shape[0] == cfg.cull_capacity)

    def consumed(self) -> bool:
        """Whether any buffer was donated to a later call (and deleted)."""
        return any(isinstance(a, jax.Array) and a.is_deleted() for a in self)


def no_buffers(dtype) -> Lists:
    """The spare :class:`Lists` of a state without spare buffers (a fresh cut's): empty NumPy
    arrays of the lists' dtypes (they match no config, so the next update allocates its
    outputs), the structure of every other state's spare."""
    ints = np.zeros(0, np.int32)
    floats = np.zeros(0, dtype)
    return Lists(ints, ints, ints, ints, floats, floats)


@partial(jax.tree_util.register_dataclass,
          data_fields=["lists", "spare", "pose", "kappa", "has_margins", "wide",
                       "skip_certificates"],
          meta_fields=["config", "tree", "kind", "resolution"])
@dataclass(frozen=True, eq=False)
class CutState:
    """What an update needs from a one-device cut, typed.

    Fields:
        config: the static :class:`~jaxrtg.lod.engine.Config` its buffers were made for.
        lists: :class:`Lists`, the buffers the cut's pairs are prefixes of.
        spare: :class:`Lists` of the result this one consumed, written over by the next
            update (:func:`no_buffers` where there is none: a fresh cut's).
        pose: (K, 6) float64 NumPy positions and unit axes of its views (an update bounds the
            views' motion from it).
        kappa: the weight of the distance tests in ``lists.margin`` (see
            :func:`~jaxrtg.lod.certify.view_motion`; 1.0 without margins).
        has_margins: () NumPy bool: whether ``lists.margin`` / ``culled_margin`` hold the items'
            certificates (an update's) or nothing (a cut's); the update program reads it as a
            traced flag (with the other conditions of
            :func:`~jaxrtg.lod.updates._certifiable`), so certified or not it is one program.
        tree: the :class:`~jaxrtg.lod.tree.TreeFingerprint` of the tree it was computed on.
        kind, resolution: its views' kind and resolution.
        wide: () NumPy bool: whether the update that made it needed the wide program (more
            items to expand than the frame loop's buffer holds, see
            :func:`~jaxrtg.lod.update_kernel.seed_rows`); the next update then starts there
            instead of running the frame loop's program first and overflowing (one run, not
            two). An update whose items to expand fit that buffer clears it.
        skip_certificates: () NumPy bool: the update that made it had (or, uncertified, would
            have had under the same motion) more suspects than their buffer holds; the next
            update tests every item instead of trying the certificates first and redoing.
    """

    config: Config
    lists: Lists
    spare: Lists
    pose: np.ndarray
    kappa: float
    has_margins: np.ndarray
    tree: TreeFingerprint
    kind: str
    resolution: int
    wide: np.ndarray = np.bool_(False)
    skip_certificates: np.ndarray = np.bool_(False)


@partial(jax.tree_util.register_dataclass,
          data_fields=["view", "node", "offsets", "count", "culled", "overflow",
                       "stats", "state"],
          meta_fields=["tau", "cull_backfaces"])
@dataclass(frozen=True, eq=False)
class Cut:
    """One level-of-detail cut per view, as a flat list of (view, node) pairs sorted by view.

    Fields: ``view``, ``node`` (P,) int32 emitted pairs (within a view in traversal order);
    ``offsets`` (K+1,) and ``count`` (K,) int32 per view; ``culled``: :class:`Pairs` of culled
    nodes, kept as markers for incremental updates; ``overflow``: True when a buffer was too
    small and this is a valid coarser cut (the cut so far plus the pending frontier, emitted as
    is); ``stats``: dict of ints: tests (the (view, node) tests a breadth-first traversal
    needs), passes, max_live (the most emitted plus frontier pairs after any pass), capacity,
    retries, chunk, required_capacity (the smallest capacity that holds this cut, when not
    overflowed; per device for a multi-device cut), and for updates expanded, collapsed,
    certified (items kept untested), certified_update (bool); ``tau``, ``cull_backfaces``: the
    parameters it was computed with; ``state``: its :class:`CutState` (None for a multi-device
    cut, which cannot be updated).
    """

    view: jax.Array
    node: jax.Array
    offsets: jax.Array
    count: jax.Array
    culled: Pairs
    overflow: bool
    stats: dict
    tau: float
    cull_backfaces: bool
    state: CutState | None = None

    def __len__(self) -> int:
        return int(self.node.shape[0])
