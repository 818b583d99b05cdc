"""Counter-clockwise ordered vertex one-rings (see :mod:`jaxrtg.mesh.topology` for the
conventions)."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.corners import _as_faces, _corners


# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class OneRings:
    """Vertex one-rings, ordered counter-clockwise around each vertex (seen from outside).

    CSR layout: the ring of vertex ``v`` is ``indices[offsets[v]:offsets[v + 1]]``.

    Attributes:
        offsets: (V + 1,) int64 ring offsets.
        indices: (sum valence,) int32 edge-neighbours in CCW order. An interior ring is cyclic
            and starts at the ``next`` vertex of the lowest-numbered incident face. A boundary
            ring starts at the neighbour across the boundary edge that comes first CCW and ends
            at the neighbour across the other boundary edge.
        boundary: (V,) bool, the vertex lies on a boundary edge.
        valence: (V,) int32 ring length (faces + 1 on the boundary, 0 for unused vertices).
        ring_face_offsets: (V + 1,) int64 offsets into ``ring_faces``.
        ring_faces: (sum faces,) int32 incident faces in the same CCW order: face ``j`` of the
            ring lies between neighbours ``j`` and ``j + 1`` (cyclically for interior rings).
        ring_corners: (sum faces,) int32 position of the vertex inside each ring face.

    Example:
        >>> from jaxrtg.mesh import octahedron
        >>> r = one_rings(octahedron().faces)
        >>> r.valence.tolist()
        [4, 4, 4, 4, 4, 4]
    """

    offsets: np.ndarray
    indices: np.ndarray
    boundary: np.ndarray
    valence: np.ndarray
    ring_face_offsets: np.ndarray
    ring_faces: np.ndarray
    ring_corners: np.ndarray

    def ring(self, v: int) -> np.ndarray:
        """The CCW neighbours of vertex ``v``."""
        return self.indices[self.offsets[v]:self.offsets[v + 1]]

    def faces_of(self, v: int) -> np.ndarray:
        """The incident faces of vertex ``v`` in CCW order."""
        return self.ring_faces[self.ring_face_offsets[v]:self.ring_face_offsets[v + 1]]


def _list_rank(succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of every node to the tail of its list by pointer jumping.

    Args:
        succ: (N,) successor index or -1 for tails.

    Returns:
        dist: (N,) steps to the tail.
        on_cycle: (N,) bool, the node never reaches a tail.
    """
    n = len(succ)
    is_tail = succ < 0
    nxt = np.where(is_tail, np.arange(n), succ)
    dist = (~is_tail).astype(np.int64)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        dist = dist + dist[nxt]
        nxt = nxt[nxt]
    return dist, ~is_tail[nxt]


def one_rings(faces, face_sizes=None, *, num_vertices: int | None = None) -> OneRings:
    """Counter-clockwise ordered one-rings of every vertex.

    Args:
        faces: (F, k) int32 consistently oriented faces (or a Mesh).
        face_sizes: (F,) int32 for -1 padded polygon faces.
        num_vertices: V, to include trailing unused vertices (default: max index + 1).

    Returns:
        :class:`OneRings`.

    Raises:
        InputError: a half-edge used twice (non-manifold edge or inconsistent orientation), or
            a non-manifold vertex (its faces form more than one fan).
    """
    f, s, nv = _as_faces(faces, face_sizes, num_vertices)
    c = _corners(f, s)
    h = len(c.vertex)
    key_out = c.vertex * max(nv, 1) + c.next    # half-edge v -> next
    key_in = c.vertex * max(nv, 1) + c.prev     # the CCW-next face around v leaves along v -> prev
    order = np.argsort(key_out, kind="stable")
    sorted_out = key_out[order]
    dup = np.flatnonzero(sorted_out[1:] == sorted_out[:-1])
    if len(dup):
        a, b = order[dup[0]], order[dup[0] + 1]
        raise InputError(
            f"half-edge ({int(c.vertex[a])} -> {int(c.next[a])}) is used by faces {int(c.face[a])} "
            f"and {int(c.face[b])}: non-manifold edge or inconsistent orientation")
    pos = np.searchsorted(sorted_out, key_in)
    pos_c = np.minimum(pos, max(h - 1, 0))
    found = (pos < h) & (sorted_out[pos_c] == key_in) if h else np.zeros(0, bool)
    succ = np.where(found, order[pos_c], -1)

    corners_per_v = np.bincount(c.vertex, minlength=nv)
    has_pred = np.zeros(h, bool)
    has_pred[succ[succ >= 0]] = True
    heads_per_v = np.bincount(c.vertex[~has_pred], minlength=nv)
    if np.any(heads_per_v > 1):
        v = int(np.flatnonzero(heads_per_v > 1)[0])
        raise InputError(f"vertex {v} is non-manifold: its faces form {int(heads_per_v[v])} "
                         "separate fans")
    boundary = heads_per_v == 1
    # Interior vertices: cut each cycle before the vertex's first (lowest face) corner.
    first = np.full(nv, -1, np.int64)
    used_v, first_corner = np.unique(c.vertex, return_index=True)  # corners are face-major
    first[used_v] = first_corner
    interior_head = first[c.vertex] == np.arange(h)
    interior_head &= ~boundary[c.vertex]
    cut = (succ >= 0) & interior_head[np.maximum(succ, 0)]
    succ = np.where(cut, -1, succ)
    dist, on_cycle = _list_rank(succ)
    if np.any(on_cycle):
        v = int(c.vertex[np.flatnonzero(on_cycle)[0]])
        raise InputError(f"vertex {v} is non-manifold: its faces form more than one fan")

    face_off = np.concatenate([[0], np.cumsum(corners_per_v)]).astype(np.int64)
    slot = face_off[c.vertex] + (corners_per_v[c.vertex] - 1 - dist)
    ring_faces = np.empty(h, np.int32)
    ring_corners = np.empty(h, np.int32)
    ring_faces[slot] = c.face
    ring_corners[slot] = c.slot

    valence = (corners_per_v + boundary).astype(np.int32)
    offsets = np.concatenate([[0], np.cumsum(valence)]).astype(np.int64)
    indices = np.empty(int(offsets[-1]), np.int32)
    pos_in_ring = corners_per_v[c.vertex] - 1 - dist
    indices[offsets[c.vertex] + pos_in_ring] = c.next
    tails = dist == 0
    tb = tails & boundary[c.vertex]
    indices[offsets[c.vertex[tb]] + corners_per_v[c.vertex[tb]]] = c.prev[tb]
    return OneRings(offsets=offsets, indices=indices, boundary=boundary, valence=valence,
                    ring_face_offsets=face_off, ring_faces=ring_faces, ring_corners=ring_corners)
