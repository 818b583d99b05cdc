"""The control mesh as the plan reads it: eager input checks, then level 0 with its tags.

:func:`control_level` checks the faces, options and tags (every problem an
:class:`~jaxrtg.InputError` naming the input's own face, vertex or tag index, before any work)
and returns the :class:`~jaxrtg.subdiv.refine.Level` the initial steps start from, with
OpenSubdiv's treatment of boundaries and tags (``Far::TopologyRefinerFactory``):

- boundary edges are infinitely sharp (sharpness 10) for every ``boundary`` option;
- ``boundary="edgecorner"`` (alias ``"corner"``) also makes every topological corner (a vertex
  with one face and two edges) infinitely sharp;
- ``boundary="none"`` makes holes of the faces around boundary vertices whose boundary edges
  were not tagged infinitely sharp (they shape their neighbours but are not output);
- crease sharpness is clamped below at 0 and stored as float32 (10 or more is infinite); a
  crease on a boundary edge is infinite anyway; a later tag on the same edge wins.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.rings import one_rings
from jaxrtg.mesh.topology import edges as mesh_edges
from jaxrtg.subdiv.refine import BETAS, CREASE_METHODS, INFINITE, SCHEMES, Level, level_from_faces

BOUNDARIES = ("edge", "edgecorner", "none")
BOUNDARY_ALIASES = {"corner": "edgecorner"}
NORMALS = ("shading", "limit", "none")
INT32_MAX = np.iinfo(np.int32).max


@dataclasses.dataclass(frozen=True)
class Tags:
    """Crease, corner and hole tags of a control mesh (input vertex and face indices).

    Attributes:
        creases: (K, 2) int64 vertex pairs; crease_sharpness: (K,) float64.
        corners: (C,) int64 vertices; corner_sharpness: (C,) float64.
        holes: (H,) int64 faces.
    """

    creases: np.ndarray
    crease_sharpness: np.ndarray
    corners: np.ndarray
    corner_sharpness: np.ndarray
    holes: np.ndarray

    def key(self) -> bytes:
        """Bytes identifying the tags (for the plan cache)."""
        return b"|".join(np.ascontiguousarray(a).tobytes() for a in dataclasses.astuple(self))


def _int_array(a, what: str, shape_hint: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.size == 0:
        return arr.astype(np.int64).reshape(-1) if arr.ndim <= 1 else arr.astype(np.int64)
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(np.mod(arr, 1) == 0):
            raise InputError(f"{what} must be integers, got dtype {arr.dtype}")
        raise InputError(f"{what} must be integers {shape_hint}, got dtype {arr.dtype}")
    big = arr > INT32_MAX
    if np.any(big):
        at = tuple(int(i) for i in np.argwhere(big)[0])
        raise InputError(f"{what}{list(at)} = {int(arr[at])} is beyond the int32 index range")
    return arr.astype(np.int64)


def read_faces(faces, face_sizes=None):
    """(padded faces (F, k) int64, sizes (F,) int64) from an array, a list of polygons or a
    Mesh's arrays; -1 after a face's last corner is padding."""
    if isinstance(faces, (list, tuple)) and faces and not np.isscalar(faces[0]) \
            and len({len(f) for f in faces}) > 1:
        k = max(len(f) for f in faces)
        faces = [list(f) + [-1] * (k - len(f)) for f in faces]
    f = np.asarray(faces)
    if f.ndim != 2:
        raise InputError(f"faces must be (F, k), got shape {f.shape}")
    if len(f) == 0:
        raise InputError("faces is empty")
    f = _int_array(f, "faces", "(vertex indices)")
    if face_sizes is None:
        pad = f < 0
        tail = np.flip(np.cumprod(np.flip(pad, 1), 1), 1).astype(bool)   # trailing -1 only
        if np.any(pad & ~tail):
            fi, ci = (int(x) for x in np.argwhere(pad & ~tail)[0])
            raise InputError(f"face {fi} has a negative index {int(f[fi, ci])} at corner {ci} "
                             "(-1 padding is only allowed after a face's last corner)")
        sizes = f.shape[1] - tail.sum(1)
    else:
        sizes = np.asarray(face_sizes, np.int64).reshape(-1)
    small = sizes < 3
    if np.any(small):
        fi = int(np.flatnonzero(small)[0])
        raise InputError(f"face {fi} has {int(sizes[fi])} corners (need at least 3)")
    return f, sizes


def check_options(*, level, scheme, beta, boundary, crease_method, normals) -> str:
    """Eager option checks; returns the canonical boundary name."""
    if scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if beta not in BETAS:
        raise InputError(f"beta must be one of {BETAS}, got {beta!r}")
    boundary = BOUNDARY_ALIASES.get(boundary, boundary)
    if boundary not in BOUNDARIES:
        raise InputError(f"boundary must be one of {BOUNDARIES} (or 'corner' for 'edgecorner'), "
                         f"got {boundary!r}")
    if crease_method not in CREASE_METHODS:
        raise InputError(f"crease_method must be one of {CREASE_METHODS}, got {crease_method!r}")
    if normals not in NORMALS:
        raise InputError(f"normals must be one of {NORMALS}, got {normals!r}")
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)):
        raise InputError(f"level must be an integer >= 1, got {level!r}")
    if level < 1:
        raise InputError(f"level must be >= 1, got {level}")
    return boundary


def read_tags(nv: int, nf: int, *, creases=None, corners=None, holes=None) -> Tags:
    """Tags from ``creases=(pairs (K, 2), sharpness (K,) or scalar)``, ``corners=(vertices (C,),
    sharpness)``, ``holes=faces (H,)``; checks ranges and sharpness (finite, >= 0)."""
    def pair(tag, what, width):
        if tag is None:
            return np.zeros((0, width) if width else (0,), np.int64), np.zeros(0)
        try:
            idx, sharp = tag
        except (TypeError, ValueError):
            raise InputError(f"{what} must be a pair (indices, sharpness)") from None
        idx = _int_array(np.asarray(idx).reshape((-1, width) if width else -1), what, "")
        s = np.broadcast_to(np.asarray(sharp, np.float64), (len(idx),)).copy() if np.ndim(sharp) == 0 \
            else np.asarray(sharp, np.float64).reshape(-1)
        if len(s) != len(idx):
            raise InputError(f"{what}: {len(idx)} entries but {len(s)} sharpness values")
        bad = ~np.isfinite(s) | (s < 0)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"{what} {i} has sharpness {s[i]} (need a finite value >= 0)")
        out = (idx < 0) | (idx >= nv)
        if np.any(out):
            i = int(np.argwhere(out)[0, 0])
            raise InputError(f"{what} {i} names a vertex outside [0, {nv}): {idx[i].tolist()}")
        return idx, s

    ck, cs = pair(creases, "crease", 2)
    vk, vsharp = pair(corners, "corner", 0)
    h = np.zeros(0, np.int64) if holes is None else _int_array(np.asarray(holes).reshape(-1), "holes", "")
    out = (h < 0) | (h >= nf)
    if np.any(out):
        i = int(np.flatnonzero(out)[0])
        raise InputError(f"hole {i} names face {int(h[i])}, outside [0, {nf})")
    return Tags(ck, cs, vk, vsharp, np.unique(h))


def check_topology(f: np.ndarray, sizes: np.ndarray, nv: int, scheme: str) -> None:
    """Non-manifold edges and vertices, inconsistent orientation, repeated corners, Loop's
    triangles and its valence-2 vertices: InputError naming the input elements."""
    valid = np.arange(f.shape[1])[None, :] < sizes[:, None]
    srt = np.sort(np.where(valid, f, -1 - np.arange(f.shape[1])[None, :]), axis=1)
    rep = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    if np.any(rep):
        fi = int(np.flatnonzero(rep)[0])
        raise InputError(f"face {fi} repeats a vertex: {f[fi, :sizes[fi]].tolist()}")
    if scheme == "loop" and np.any(sizes != 3):
        fi = int(np.flatnonzero(sizes != 3)[0])
        raise InputError(f"scheme 'loop' needs triangles: face {fi} has {int(sizes[fi])} corners "
                         "(use scheme='catmark' or 'bilinear' for quads and polygons)")
    f32 = np.where(valid, f, -1).astype(np.int32)
    s32 = sizes.astype(np.int32)
    e = mesh_edges(f32, s32)
    if np.any(e.nonmanifold):
        k = int(np.flatnonzero(e.nonmanifold)[0])
        a, b = e.vertices[k].tolist()
        users = np.flatnonzero(np.any(e.face_edges == k, axis=1)).tolist()
        raise InputError(f"edge ({a}, {b}) is non-manifold: shared by {int(e.count[k])} faces "
                         f"{users[:6]}")
    one_rings(f32, s32, num_vertices=nv)   # inconsistent orientation, non-manifold vertices
    if scheme == "loop":
        # Two triangles sharing two edges at an interior vertex of valence 2 make Loop's split
        # put two distinct edges between the same two new vertices (a multigraph).
        faces_per_v = np.bincount(f[valid], minlength=nv)
        bnd = np.zeros(nv, bool)
        bnd[e.vertices[e.boundary].ravel()] = True
        two = (faces_per_v == 2) & ~bnd
        if np.any(two):
            v = int(np.flatnonzero(two)[0])
            fs = np.flatnonzero(np.any(f == v, axis=1)).tolist()
            raise InputError(f"vertex {v} is interior with only 2 faces {fs}: they share two "
                             "edges, which Loop's split turns into parallel edges (unsupported)")


def control_level(f: np.ndarray, sizes: np.ndarray, nv: int, tags: Tags, *, boundary: str) -> Level:
    """Level 0 of the control mesh with OpenSubdiv's boundary and tag treatment (see module)."""
    valid = np.arange(f.shape[1])[None, :] < sizes[:, None]
    corners = f[valid]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    sharp = np.zeros(0, np.float32)

    def edge_sharpness(edges):
        out = np.zeros(len(edges), np.float32)
        if len(tags.creases):
            keys = edges[:, 0] * nv + edges[:, 1]
            lo = np.minimum(tags.creases[:, 0], tags.creases[:, 1])
            hi = np.maximum(tags.creases[:, 0], tags.creases[:, 1])
            tkeys = lo * nv + hi
            pos = np.searchsorted(keys, tkeys)
            pos_c = np.minimum(pos, len(keys) - 1)
            missing = keys[pos_c] != tkeys
            if np.any(missing):
                i = int(np.flatnonzero(missing)[0])
                raise InputError(f"crease {i} ({int(tags.creases[i, 0])}, {int(tags.creases[i, 1])}) "
                                 "is not an edge of the mesh")
            out[pos_c] = np.maximum(tags.crease_sharpness, 0).astype(np.float32)  # last one wins
        nonlocal sharp
        sharp = out
        return out

    vsharp = np.zeros(nv, np.float32)
    vsharp[tags.corners] = tags.corner_sharpness.astype(np.float32)
    hole = np.zeros(len(sizes), bool)
    hole[tags.holes] = True
    level = level_from_faces(corners, offsets, nv, edge_sharpness=edge_sharpness,
                             vertex_sharpness=vsharp, hole=hole)
    ev = level.edges
    nfaces = np.bincount(corners, minlength=nv)
    nedges = np.bincount(ev.ravel(), minlength=nv)
    bedge = level.edge_faces == 1
    if boundary == "edgecorner":
        corner = (nfaces == 1) & (nedges == 2)
        vsharp = np.where(corner, INFINITE, level.vertex_sharpness)
    else:
        vsharp = level.vertex_sharpness
    if boundary == "none":
        # Faces around boundary vertices with a boundary edge not tagged infinitely sharp.
        soft = bedge & (sharp < INFINITE)
        bad_v = np.zeros(nv, bool)
        bad_v[ev[soft].ravel()] = True
        face = np.repeat(np.arange(len(sizes)), sizes)
        hole = hole.copy()
        hole[np.unique(face[bad_v[corners]])] = True
    return dataclasses.replace(level, vertex_sharpness=vsharp, hole=hole)
