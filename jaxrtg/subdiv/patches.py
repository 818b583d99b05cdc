"""Patches of the coarse mesh and their configuration keys, from local topology (vectorized NumPy).

A patch is a face of the coarse mesh M_k (all triangles for loop, all quads otherwise) plus every
face around its corners: 12 points for a regular triangle, 16 for a regular quad, N + 6 and
2N + 8 with one valence-N vertex. Its **canonical local form** comes from a fixed walk: for each
corner j of the (rotated) face, the faces around that corner counter-clockwise starting from the
face, then (if the fan is open) clockwise; every visited face is written as its vertices starting
at that corner. The vertex ids of this sequence, renumbered by first appearance, with a flag per
corner telling whether its fan closed, form the **key**; when the mesh carries sharpness tags
the key also holds the sharpness (float32 bits) of every side and corner of every visited face.
Patches with equal keys have the same local topology and tags with the same labelling, so one
basis function table serves them all, and the first-appearance order is the patch's control
point order (corner j = local j). Valence, boundary position, tags and any wrap-around of small
meshes are all in the key; nothing is enumerated by hand.

Rotation: quads and loop's corner triangles keep their natural first corner (the child of an
old vertex, the only corner that can be extraordinary for loop); loop's centre triangles take
the rotation whose key hash is smallest (verified exactly), so regular patches share one key.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError


@dataclasses.dataclass(frozen=True, eq=False)
class HalfEdges:
    """Half-edge ``h = d f + i`` runs from ``faces[f, i]`` to ``faces[f, (i + 1) % d]``."""

    origin: np.ndarray
    dest: np.ndarray
    nxt: np.ndarray
    prv: np.ndarray
    twin: np.ndarray  # -1 on the boundary

    @classmethod
    def of(cls, faces: np.ndarray, num_vertices: int) -> "HalfEdges":
        F = np.asarray(faces, np.int64)
        d = F.shape[1]
        h = np.arange(d * len(F))
        f, i = h // d, h % d
        origin = F[f, i]
        dest = F[f, (i + 1) % d]
        key = origin * num_vertices + dest
        order = np.argsort(key)
        sk = key[order]
        if len(sk) > 1 and np.any(sk[1:] == sk[:-1]):
            raise AssertionError("coarse mesh has a half-edge used twice")
        tkey = dest * num_vertices + origin
        pos = np.minimum(np.searchsorted(sk, tkey), len(sk) - 1)
        twin = np.where(sk[pos] == tkey, order[pos], -1)
        return cls(origin, dest, d * f + (i + 1) % d, d * f + (i - 1) % d, twin)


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

    One sort per row of ``value * W + column`` (distinct, so no stable argsort is needed): each
    run of equal values starts at its first column.

    Returns (labels like vals, controls (T, Smax) the original value of each label, -1 padded).
    """
    T, W = vals.shape
    if T == 0:
        return np.full((0, W), -1, np.int64), np.full((0, 0), -1, np.int64)
    top = int(vals.max()) + 2
    dt = np.int32 if top * W < 2 ** 31 else np.int64
    col = np.arange(W, dtype=dt)
    comp = np.where(vals >= 0, vals.astype(dt) * dt(W), dt(top - 1) * dt(W)) + col[None, :]
    comp.sort(axis=1)
    sv, pos = comp // dt(W), comp % dt(W)
    new = np.ones((T, W), bool)
    new[:, 1:] = sv[:, 1:] != sv[:, :-1]
    new &= sv != top - 1
    start = np.maximum.accumulate(np.where(new, col[None, :], 0), axis=1)
    first_col = np.take_along_axis(pos, start, 1)                 # first column of each run
    rows = np.arange(T)[:, None] * W
    first = np.empty(T * W, dt if T * W < 2 ** 31 else np.int64)
    first[(rows + pos).ravel()] = first_col.ravel()
    first = first.reshape(T, W)
    is_first = np.zeros(T * W, bool)
    is_first[(rows + pos)[new]] = True
    is_first = is_first.reshape(T, W)
    lab_at = np.cumsum(is_first, axis=1, dtype=np.int32) - 1
    labels = np.where(vals >= 0, np.take_along_axis(lab_at, first, 1), -1).astype(np.int64)
    smax = int(lab_at[:, -1].max()) + 1
    controls = np.full((T, smax), -1, np.int64)
    r, c = np.nonzero(is_first)
    controls[r, lab_at[r, c]] = vals[r, c]
    return labels, controls


def _relabel_by_shape(vals: np.ndarray, shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_relabel`, sorting only one row per walk shape (``shape`` (T,): equal for rows
    whose fans have the same filled slots and closed flags; any grouping is correct).

    The first row of each shape is relabelled; every other row is predicted from it (its
    controls are its values at the template's first-appearance columns) and the prediction is
    verified exactly: the row's values are the controls at the template's labels and its
    controls are distinct. Rows that fail (a patch whose ring wraps onto itself) are relabelled
    from scratch.
    """
    T, W = vals.shape
    if T == 0:
        return _relabel(vals)
    _, first, inv = np.unique(shape, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    tl, tc = _relabel(vals[first])                       # (G, W) labels, (G, Smax)
    smax = tc.shape[1]
    # First column of each label in each template (W for missing labels).
    lab = np.where(tl >= 0, tl, smax)
    col = np.full((len(first), smax + 1), W, np.int64)
    np.minimum.at(col, (np.repeat(np.arange(len(first)), W), lab.ravel()),
                  np.tile(np.arange(W), len(first)))
    col = col[:, :smax]
    padded = np.concatenate([vals, np.full((T, 1), -1, vals.dtype)], 1)
    controls = np.take_along_axis(padded, col[inv], 1)                 # (T, Smax), -1 padded
    labels = tl[inv]
    pred = np.where(labels >= 0, np.take_along_axis(controls, np.maximum(labels, 0), 1), -1)
    srt = np.sort(controls, axis=1)
    distinct = ~np.any((srt[:, 1:] == srt[:, :-1]) & (srt[:, 1:] >= 0), axis=1)
    bad = np.flatnonzero(~(np.all(pred == vals, axis=1) & distinct))
    if len(bad):
        bl, bc = _relabel(vals[bad])
        if bc.shape[1] > smax:
            controls = np.pad(controls, ((0, 0), (0, bc.shape[1] - smax)), constant_values=-1)
        labels = labels.copy()
        labels[bad] = bl
        controls[bad] = -1
        controls[bad, :bc.shape[1]] = bc
    # A row's controls beyond its own support stay -1 (shorter configurations in the group).
    width = int((controls >= 0).sum(1).max())
    return labels, controls[:, :width]


def _walk(he: HalfEdges, d: int, faces: np.ndarray, rot: np.ndarray, slots: int):
    """Visited half-edges of faces ``faces`` with corner 0 = corner ``rot``: (T, d, 2 slots - 1),
    and the closed flags (T, d)."""
    fans, flags = [], []
    for j in range(d):
        fan, closed = _fan(he, d * faces + (rot + j) % d, slots)
        fans.append(fan)
        flags.append(closed)
    return np.stack(fans, 1), np.stack(flags, 1)


def _face_from(he: HalfEdges, hh: np.ndarray, d: int) -> list[np.ndarray]:
    """The d half-edges of each visited face, starting at ``hh``."""
    out = [hh]
    for _ in range(d - 1):
        out.append(he.nxt[out[-1]])
    return out


def _keys(he, d, faces, rot, slots, edge_bits, vertex_bits):
    """Key rows and control lists of ``faces`` with corner 0 = corner ``rot``."""
    fans, flags = _walk(he, d, faces, rot, slots)
    T = len(faces)
    valid = fans >= 0
    hh = np.maximum(fans, 0)
    sides = _face_from(he, hh, d)
    verts = np.stack([he.origin[s] for s in sides], -1)               # (T, d, W, d)
    verts = np.where(valid[..., None], verts, -1)
    shape = np.concatenate([valid.reshape(T, -1), flags], 1).astype(np.int64)
    labels, controls = _relabel_by_shape(verts.reshape(T, -1), _hash(shape))
    parts = [labels, flags.astype(np.int64)]
    if edge_bits is not None:
        tag = np.stack([edge_bits[s] for s in sides] + [vertex_bits[he.origin[s]] for s in sides], -1)
        parts.append(np.where(valid[..., None], tag, -1).reshape(T, -1))
    return np.concatenate(parts, 1), controls


def _multipliers(width: int) -> np.ndarray:
    """Odd 64-bit multipliers for column positions (splitmix64 of the position)."""
    z = (np.arange(width, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15))
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return z | np.uint64(1)


def _hash(rows: np.ndarray) -> np.ndarray:
    """64-bit hash of each row (wrapping arithmetic); any width."""
    r = (rows + 2).astype(np.uint64)
    m = _multipliers(rows.shape[1])
    with np.errstate(over="ignore"):
        return (r * m[None, :]).sum(1, dtype=np.uint64) ^ \
            ((r[:, ::-1] * m[None, :]).sum(1, dtype=np.uint64) * np.uint64(3))


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    return np.pad(a, ((0, 0), (0, width - a.shape[1])), constant_values=-1)


@dataclasses.dataclass(frozen=True, eq=False)
class Patches:
    """Every coarse face as a patch.

    Attributes:
        rotation: (F,) int8 which corner of the face is local corner 0.
        config: (F,) int32 configuration index (into ``keys``).
        controls: (F, Smax) int64 control points (coarse vertex ids) in local order, -1 padded.
        support: (F,) int32 number of control points.
        keys: list of key rows (int64 arrays), one per configuration.
        face_size: d (3 or 4).
        tagged: whether the keys carry sharpness columns.
    """

    rotation: np.ndarray
    config: np.ndarray
    controls: np.ndarray
    support: np.ndarray
    keys: list
    face_size: int
    tagged: bool


def build_patches(faces: np.ndarray, num_vertices: int, *, natural: int, edge_sharpness=None,
                  side_edge=None, vertex_sharpness=None) -> Patches:
    """Canonical patches of the coarse mesh ``faces`` (F, d).

    Args:
        faces: (F, d) int coarse faces.
        num_vertices: coarse vertex count.
        natural: faces ``< natural`` keep rotation 0; the rest take the smallest-hash rotation.
        edge_sharpness, side_edge, vertex_sharpness: the coarse level's tags (float32 (E,),
            (F d,) edge of each side, float32 (V,)); None when the mesh has no tags.
    """
    F = np.asarray(faces, np.int64)
    nf, d = F.shape
    he = HalfEdges.of(F, num_vertices)
    tagged = edge_sharpness is not None
    edge_bits = vertex_bits = None
    if tagged:
        edge_bits = np.asarray(edge_sharpness, np.float32).view(np.int32).astype(np.int64)[side_edge]
        vertex_bits = np.asarray(vertex_sharpness, np.float32).view(np.int32).astype(np.int64)
    valence = np.bincount(F.ravel(), minlength=num_vertices)
    # Patches are walked in buckets of equal largest corner valence (keys as wide as needed).
    bucket = valence[F].max(1) + 1       # walk slots: the face's largest corner valence + 1
    rotation = np.zeros(nf, np.int64)
    parts = []                                   # (faces, keys, controls, hashes) per bucket
    for b in np.unique(bucket):
        sel = np.flatnonzero(bucket == b)
        slots = int(b)
        nat, other = sel[sel < natural], sel[sel >= natural]
        got = []
        if len(nat):
            k, c = _keys(he, d, nat, np.zeros(len(nat), np.int64), slots, edge_bits, vertex_bits)
            got.append((nat, k, c, _hash(k)))
        if len(other):
            rots = [_keys(he, d, other, np.full(len(other), r, np.int64), slots, edge_bits,
                          vertex_bits) for r in range(d)]
            h = np.stack([_hash(k) for k, _ in rots])
            best = np.argmin(h, axis=0)
            cols = np.arange(len(other))
            rotation[other] = best
            w = max(c.shape[1] for _, c in rots)
            got.append((other, np.stack([k for k, _ in rots])[best, cols],
                        np.stack([_pad(c, w) for _, c in rots])[best, cols], h[best, cols]))
        width = max(c.shape[1] for _, _, c, _ in got)
        pad = lambda a: _pad(a, width)  # noqa: E731
        parts.append((np.concatenate([g[0] for g in got]), np.concatenate([g[1] for g in got]),
                      np.concatenate([pad(g[2]) for g in got]), np.concatenate([g[3] for g in got])))
    smax = max(c.shape[1] for _, _, c, _ in parts)
    controls = np.full((nf, smax), -1, np.int64)
    config = np.zeros(nf, np.int64)
    keys = []
    for idx, k, c, h in parts:
        controls[idx, :c.shape[1]] = c
        _, first, inv = np.unique(h, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        if not np.array_equal(k, k[first][inv]):
            raise AssertionError("configuration key hash collision")
        config[idx] = len(keys) + inv
        keys += [k[i] for i in first]
    support = (controls >= 0).sum(1)
    return Patches(rotation=rotation.astype(np.int8), config=config.astype(np.int32),
                   controls=controls, support=support.astype(np.int32), keys=keys, face_size=d,
                   tagged=tagged)


def local_mesh(key: np.ndarray, d: int, tagged: bool):
    """The canonical local mesh of a key: (faces (m, d) int64 in local labels, centre first;
    side sharpness (m, d) float32 of side i of each face; corner sharpness (m, d) float32),
    the sharpness arrays None when untagged."""
    W = (len(key) - d) // (d * d * (3 if tagged else 1))
    body = key[:d * W * d].reshape(-1, d)
    tags = key[d + d * W * d:].reshape(-1, 2 * d) if tagged else None
    valid = body[:, 0] >= 0
    faces = body[valid]
    r = np.argmin(faces, axis=1)
    roll = (r[:, None] + np.arange(d)[None, :]) % d
    rolled = np.take_along_axis(faces, roll, 1)
    _, first = np.unique(rolled, axis=0, return_index=True)
    keep = np.sort(first)
    if not tagged:
        return rolled[keep], None, None
    t = tags[valid]
    es = np.take_along_axis(t[:, :d], roll, 1)[keep].astype(np.int32).view(np.float32)
    vs = np.take_along_axis(t[:, d:], roll, 1)[keep].astype(np.int32).view(np.float32)
    return rolled[keep], es, vs


def check_valence(faces: np.ndarray, num_vertices: int, limit: int = 1 << 16) -> None:
    """Refuse vertex valences whose patch walks would not fit in memory (InputError)."""
    valence = np.bincount(np.asarray(faces).ravel(), minlength=num_vertices)
    if len(valence) and valence.max() > limit:
        v = int(np.argmax(valence))
        raise InputError(f"vertex {v} has valence {int(valence[v])}, above the supported {limit}")
