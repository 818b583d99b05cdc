"""Patches of M1 and their configuration keys, derived from local topology (vectorized NumPy).

A patch is an M1 triangle plus every face around its three corners. Its **canonical local
form** comes from a fixed walk: for corner j = 0, 1, 2 of the (rotated) triangle, the faces
around that corner counter-clockwise starting from the triangle, then (if the fan is open)
clockwise; every visited face is written as its three vertices starting at that corner. The
vertex ids of this sequence, renumbered in order of first appearance, are the **key**: two
patches with the same key have the same local topology with the same local labelling, so one
basis function table serves both, and the first-appearance order is the patch's control point
order (corner 0 = local 0, corner 1 = 1, corner 2 = 2). Valence, boundary position and any
wrap-around of small meshes are all in the key; nothing is enumerated by hand.

Rotation: a corner triangle of M1 keeps its old vertex (the only possible extraordinary
vertex) as corner 0; a centre triangle (all corners regular) takes the rotation whose key is
smallest (by a hash of the key, verified exactly), so interior regular patches share one key.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError


@dataclasses.dataclass(frozen=True, eq=False)
class HalfEdges:
    """Half-edge ``h = 3 f + i`` runs from ``faces[f, i]`` to ``faces[f, (i + 1) % 3]``."""

    origin: np.ndarray
    dest: np.ndarray
    nxt: np.ndarray
    prv: np.ndarray
    twin: np.ndarray  # -1 on the boundary

    @classmethod
    def of(cls, faces: np.ndarray, num_vertices: int) -> "HalfEdges":
        F = np.asarray(faces, np.int64)
        h = np.arange(3 * len(F))
        f, i = h // 3, h % 3
        origin = F[f, i]
        dest = F[f, (i + 1) % 3]
        key = origin * num_vertices + dest
        order = np.argsort(key)
        sk = key[order]
        if len(sk) > 1 and np.any(sk[1:] == sk[:-1]):
            j = int(order[np.flatnonzero(sk[1:] == sk[:-1])[0]])
            raise InputError(f"half-edge ({int(origin[j])} -> {int(dest[j])}) is used twice: "
                             "non-manifold edge or inconsistent orientation")
        tkey = dest * num_vertices + origin
        pos = np.minimum(np.searchsorted(sk, tkey), len(sk) - 1)
        twin = np.where(sk[pos] == tkey, order[pos], -1)
        return cls(origin, dest, 3 * f + (i + 1) % 3, 3 * f + (i + 2) % 3, twin)


def _fan(he: HalfEdges, h0: np.ndarray, slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-edges around origin(h0): [h0, CCW..., CW...] padded with -1, and a closed flag."""
    T = len(h0)
    out = np.full((T, 2 * slots - 1), -1, np.int64)
    out[:, 0] = h0
    cur, active, closed = h0.copy(), np.ones(T, bool), np.zeros(T, bool)
    for s in range(1, slots):
        nh = np.where(active, he.twin[he.prv[cur]], -1)
        hit = active & (nh == h0)
        closed |= hit
        active &= (nh >= 0) & ~hit
        out[active, s] = nh[active]
        cur = np.where(active, nh, cur)
    if np.any(active):
        raise AssertionError("fan walk longer than the largest valence")
    cur, active = h0.copy(), ~closed
    for s in range(1, slots):
        t = np.where(active, he.twin[cur], -1)
        active &= t >= 0
        nh = np.where(active, he.nxt[np.maximum(t, 0)], -1)
        out[active, slots - 1 + s] = nh[active]
        cur = np.where(active, nh, cur)
    return out, closed


def _relabel(vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber each row's values (>= 0; -1 is padding) by order of first appearance.

    Returns (labels like vals, controls (T, Smax) the original value of each label, -1 padded).
    """
    T, W = vals.shape
    order = np.argsort(vals, axis=1, kind="stable")
    sv = np.take_along_axis(vals, order, 1)
    new = np.ones_like(sv, bool)
    new[:, 1:] = sv[:, 1:] != sv[:, :-1]
    start = np.maximum.accumulate(np.where(new, np.arange(W)[None, :], 0), axis=1)
    first_sorted = np.take_along_axis(order, start, 1)  # first position of each sorted element
    first = np.empty_like(first_sorted)
    np.put_along_axis(first, order, first_sorted, axis=1)
    is_first = (first == np.arange(W)[None, :]) & (vals >= 0)
    lab_at = np.cumsum(is_first, axis=1) - 1
    labels = np.where(vals >= 0, np.take_along_axis(lab_at, first, 1), -1)
    smax = int(is_first.sum(1).max()) if T else 0
    controls = np.full((T, smax), -1, np.int64)
    r, c = np.nonzero(is_first)
    controls[r, lab_at[r, c]] = vals[r, c]
    return labels, controls


def _keys(he: HalfEdges, faces: np.ndarray, tri: np.ndarray, rot: np.ndarray, slots: int):
    """Key rows and control lists of triangles ``tri`` with corner 0 = corner ``rot``."""
    parts, flags = [], []
    for j in range(3):
        fan, closed = _fan(he, 3 * tri + (rot + j) % 3, slots)
        valid = fan >= 0
        hh = np.maximum(fan, 0)
        trip = np.stack([he.origin[hh], he.dest[hh], he.dest[he.nxt[hh]]], -1)
        parts.append(np.where(valid[..., None], trip, -1).reshape(len(tri), -1))
        flags.append(closed)
    labels, controls = _relabel(np.concatenate(parts, 1))
    return np.concatenate([labels, np.stack(flags, 1).astype(np.int64)], 1), controls


_HASH = np.random.default_rng(20100901).integers(1, 2**63, size=4096, dtype=np.int64).astype(np.uint64) | np.uint64(1)


def _hash(rows: np.ndarray) -> np.ndarray:
    """64-bit polynomial-style hash of each row (wrapping arithmetic)."""
    r = (rows + 2).astype(np.uint64)
    with np.errstate(over="ignore"):
        return (r * _HASH[: rows.shape[1]][None, :]).sum(1, dtype=np.uint64) ^ (r[:, ::-1] * _HASH[::-1][: rows.shape[1]][None, :]).sum(1, dtype=np.uint64) * np.uint64(3)


@dataclasses.dataclass(frozen=True, eq=False)
class Patches:
    """Every M1 triangle as a patch.

    Attributes:
        rotation: (F1,) int8 which corner of ``faces[t]`` is local corner 0.
        config: (F1,) int32 configuration index (into ``keys``).
        controls: (F1, Smax) int64 control points (M1 vertex ids) in local order, -1 padded.
        support: (F1,) int32 number of control points.
        keys: list of key rows (int64 arrays), one per configuration.
    """

    rotation: np.ndarray
    config: np.ndarray
    controls: np.ndarray
    support: np.ndarray
    keys: list


def build_patches(faces1: np.ndarray, num_vertices: int, num_faces0: int) -> Patches:
    """Canonical patches of M1 (``faces1`` in :func:`~jaxrtg.subdiv.rules.loop_step`'s layout:
    ``3 * num_faces0`` corner triangles with the old vertex first, then the centres)."""
    F1 = np.asarray(faces1, np.int64)
    he = HalfEdges.of(F1, num_vertices)
    valence = np.bincount(F1.ravel(), minlength=num_vertices)
    slots = int(valence.max()) + 1
    nc = 3 * num_faces0
    corner_t = np.arange(nc)
    centre_t = np.arange(nc, len(F1))
    k_corner, c_corner = _keys(he, F1, corner_t, np.zeros(nc, np.int64), slots)
    rots = [_keys(he, F1, centre_t, np.full(len(centre_t), r, np.int64), slots) for r in range(3)]
    smax = max(c_corner.shape[1], *(c.shape[1] for _, c in rots))

    def pad(a, w):
        return np.pad(a, ((0, 0), (0, w - a.shape[1])), constant_values=-1)

    # A centre takes the rotation with the smallest key hash (any rotation-invariant choice
    # works); configurations are the distinct keys, verified exactly after hashing.
    h_corner = _hash(k_corner)
    h_rot = np.stack([_hash(k) for k, _ in rots])
    best = np.argmin(h_rot, axis=0)
    cols = np.arange(len(centre_t))
    rotation = np.concatenate([np.zeros(nc, np.int64), best])
    all_keys = np.concatenate([k_corner, np.stack([k for k, _ in rots])[best, cols]])
    all_hash = np.concatenate([h_corner, h_rot[best, cols]])
    controls = np.concatenate([pad(c_corner, smax)]
                              + [np.stack([pad(c, smax) for _, c in rots])[best, cols]])
    _, first, config = np.unique(all_hash, return_index=True, return_inverse=True)
    config = config.reshape(-1)
    if not np.array_equal(all_keys, all_keys[first][config]):
        raise AssertionError("configuration key hash collision")
    keys = [all_keys[i] for i in first]
    support = (controls >= 0).sum(1)
    return Patches(rotation=rotation.astype(np.int8), config=config.astype(np.int32).reshape(-1),
                   controls=controls, support=support.astype(np.int32), keys=keys)


def local_faces(key: np.ndarray) -> np.ndarray:
    """The canonical local mesh of a key: (m, 3) int64 faces in local labels, centre first."""
    trip = key[:-3].reshape(-1, 3)
    trip = trip[trip[:, 0] >= 0]
    # Each face appears once per fan it belongs to, rotated to that fan's corner: normalize.
    r = np.argmin(trip, axis=1)
    rolled = np.stack([trip[np.arange(len(trip)), (r + k) % 3] for k in range(3)], 1)
    _, first = np.unique(rolled, axis=0, return_index=True)
    return rolled[np.sort(first)]
