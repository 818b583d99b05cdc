"""Certificates for incremental cuts: items that provably keep their place are not re-tested.

Every item of an updated cut (an emitted node or a culled marker) carries a *margin*: how far
its view may move before the item's test or its parent's could change (see
:func:`~jaxrtg.lod.criterion.codes`, ``with_margin``). A view's move between frames is bounded
by ``mu = |dp| + D |dn|`` (D bounds the distance from the view to any node centre: all lie in
the root sphere), since every test value (d - r, d - r / sin, dot + r) moves by at most that
much.
So an item whose remaining margin exceeds ``mu`` (plus a rounding slack) keeps its code and its
parent keeps refining: it stays in the cut untested, its margin shrinks by ``mu``. Only the
other items (the *suspects*: few under small motion) are settled by the full rules.

Certificates hold for hemisphere views without back-face culling, at a fixed tau and tree;
other updates re-test every item (and compute fresh margins).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxrtg.lod.compaction import bit_counts, chunk_of, chunked_lists, pack_bits, select_bits


__all__ = ["DROP", "ITEM_CHUNK", "KAPPA_MAX", "SELECT", "SLACK", "TILE", "certify", "choose_kappa",
           "suspect_capacity", "view_motion"]

ITEM_CHUNK = 1 << 15
DROP = 3
#: Relative rounding slack of a certificate (float32 tests, scene-sized values).
SLACK = 1e-4
#: The largest weight of the "small" tests' margins (see :func:`choose_kappa`).
KAPPA_MAX = 64.0


def view_motion(old_pose: np.ndarray, new_pose: np.ndarray, root_center, root_radius,
                kappa: float = 1.0) -> np.ndarray:
    """(K, 2) float64: per view the motion bound mu and the certificates' threshold, mu plus a
    rounding slack (an item whose margin exceeds it is kept; its margin shrinks by mu).

    ``old_pose``, ``new_pose``: (K, 6) positions and unit axes; the root sphere bounds every node.
    A margin m bounds both the view-plane test's distance |dot + r| and kappa times the
    "small" tests' distances |d - r|, |d - r / s|. The first moves by at most
    ``|dp| + (D + |dp|) |dn|`` (D: the view's reach, its distance to the root sphere's far
    side), the others by at most ``|dp|``; so m shrinks by mu = the larger of the first and
    kappa |dp|.
    """
    old_pose, new_pose = np.asarray(old_pose, np.float64), np.asarray(new_pose, np.float64)
    dp = np.linalg.norm(new_pose[:, :3] - old_pose[:, :3], axis=1)
    dn = np.linalg.norm(new_pose[:, 3:] - old_pose[:, 3:], axis=1)
    reach = np.linalg.norm(old_pose[:, :3] - np.asarray(root_center, np.float64), axis=1) \
        + float(root_radius)
    mu = np.maximum(dp + (reach + dp) * dn, kappa * dp)
    slack = SLACK * max(kappa, 1.0) * (reach + np.linalg.norm(old_pose[:, :3], axis=1)
                                       + float(root_radius))
    return np.stack([mu, mu + slack], 1)


def choose_kappa(old_pose: np.ndarray, new_pose: np.ndarray, root_center, root_radius) -> float:
    """The weight of the "small" tests' margins (see :func:`view_motion`) for a cut whose views
    moved from ``old_pose`` to ``new_pose``: the ratio of the two motion bounds (median over the
    views) in [1, :data:`KAPPA_MAX`], so that under motion like this one both kinds of test
    leave as much margin. Any kappa gives valid certificates; pure translation gives 1."""
    plane = view_motion(old_pose, new_pose, root_center, root_radius)[:, 0]
    dp = np.linalg.norm(np.asarray(new_pose, np.float64)[:, :3]
                        - np.asarray(old_pose, np.float64)[:, :3], axis=1)
    num, den = float(np.median(plane)), float(np.median(dp))
    return float(np.clip(num / den, 1.0, KAPPA_MAX)) if den > 0 else (KAPPA_MAX if num > 0
                                                                       else 1.0)


def suspect_capacity(n_items: int) -> int:
    """Rows of the suspects buffer: a quarter of the items (more falls back to a full update)."""
    return max(n_items // 4, ITEM_CHUNK)


#: Suspects compacted per round of a chunk (one round unless more than 1/16 are suspects).
SELECT = ITEM_CHUNK // 16


#: Items per tile (a word of flag bits): a tile of one view reads its view's motion once (see
#: :func:`certify`), and a tile without moved items is copied as one window (see
#: :func:`~jaxrtg.lod.incremental.update`).
TILE = 32


def certify(lists, counts, motion, dm, suspects, dm_base):
    """Split the previous items of both lists (the emitted items', then the culled markers':
    ``lists`` = two (views, nodes, margins), ``counts`` = their item counts, view-sorted) into
    kept items and suspects, in one loop (:func:`~jaxrtg.lod.compaction.chunked_lists`).

    ``dm`` (contents ignored, margin dtype): list g's margins go from row g * ``dm_base``
    (>= its length + ITEM_CHUNK rows each); ``suspects``: per list the buffers (contents
    ignored) of the suspects' ``view``, ``node``, ``position`` (their rows: its suspects'
    capacity).

    Returns (dm, suspects, n_suspects, overflow), the last three per list: ``dm`` the items'
    margins less their view's motion (what the kept ones carry into the next frame), in item
    order; ``suspects`` = (view, node, position) of the other items in item order,
    ``n_suspects`` of them; ``overflow`` when they do not fit their buffers. The motion is read
    per tile of :data:`TILE` items: a tile of one view (its first and last items' views are
    equal: views are sorted) gets its view's, a tile of several views the largest of all
    views' (a lower margin: valid, a few more suspects); reading it per item would be a gather.
    Suspects are compacted without a prefix sum over the items: their flags are packed 32 to
    a word, and each suspect's row is found from the words' prefix counts
    (:func:`~jaxrtg.lod.compaction.select_bits`), :data:`SELECT` suspects per round.
    """
    cp = ITEM_CHUNK
    nt = cp // TILE
    i32 = jnp.int32
    caps = [sus[0].shape[0] for sus in suspects]
    lasts = [x[1].shape[0] - 1 for x in lists]
    mo = motion.astype(dm.dtype)
    top = jnp.max(mo, 0)
    t0 = TILE * jnp.arange(nt, dtype=i32)

    def read(views, nodes, margins, off):
        last = nodes.shape[0] - 1
        first, end = (views[jnp.minimum(i, last)] for i in (off + t0, off + t0 + TILE - 1))
        return first, end, chunk_of(margins, off, cp).reshape(nt, TILE)

    def body(c, g, off, cp):
        dm, sus, n_sus = c
        ok = off + jnp.arange(cp, dtype=i32) < jnp.where(g == 1, counts[1], counts[0])
        first, end, m = lax.switch(g, [lambda x=x: read(*x, off) for x in lists])
        mt = jnp.where((first == end)[:, None],
                       mo[jnp.clip(first, 0, mo.shape[0] - 1)], top)  # (tiles, 2)
        dm = lax.dynamic_update_slice(dm, (m - mt[:, :1]).reshape(-1), (g * dm_base + off,))
        words = pack_bits(ok & (m <= mt[:, 1:]).reshape(-1))
        inc = bit_counts(words)
        n_g = jnp.where(g == 1, n_sus[1], n_sus[0])

        def one_round(c):
            q0, sus = c
            q = q0 + jnp.arange(SELECT, dtype=i32)
            local = jnp.minimum(select_bits(words, inc, q0, SELECT), cp - 1)
            live = q < inc[-1]
            # (both lists' buffers, the other list's writes dropped: SELECT rows, not a chunk)
            vals = [jnp.where(g == 1, x1, x0) for x0, x1 in
                    zip(*[(views[jnp.minimum(off + local, lg)], nodes[jnp.minimum(off + local, lg)])
                          for (views, nodes, _), lg in zip(lists, lasts)])] + [off + local]
            sus = tuple(tuple(a.at[jnp.where(live & (g == k), n_g + q, cap)].set(
                x, mode="drop", unique_indices=True) for a, x in zip(sus[k], vals))
                for k, cap in enumerate(caps))
            return q0 + SELECT, sus

        _, sus = lax.while_loop(lambda c: c[0] < inc[-1], one_round, (i32(0), sus))
        n_sus = (n_sus[0] + jnp.where(g == 0, inc[-1], 0), n_sus[1] + jnp.where(g == 1, inc[-1], 0))
        return dm, sus, n_sus

    dm, sus, n_sus = chunked_lists(body, cp, counts, (dm, tuple(map(tuple, suspects)),
                                                      (i32(0), i32(0))), tail=1)
    return dm, sus, n_sus, [n > cap for n, cap in zip(n_sus, caps)]
