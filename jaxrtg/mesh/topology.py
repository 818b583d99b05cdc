"""Mesh topology on the host: unique edges, edge-face adjacency, ordered one-rings, valences,
boundary loops, connected components, extraordinary vertices.

Every function takes a faces array, (F, k) int32, plus ``face_sizes`` (F,) for -1 padded polygon
faces (see :class:`jaxrtg.mesh.Mesh`), or a :class:`~jaxrtg.mesh.Mesh` directly. One NumPy code
path serves triangles, quads and polygons so that every consumer sees the same conventions;
libigl computes the triangle case where it has the routine (``unique_edge_map``,
``vertex_triangle_adjacency``, ``vertex_components``) and is the test oracle for the rest.

Conventions:
    * Side ``i`` of a face goes from corner ``i`` to corner ``(i + 1) % size``.
    * Edges are sorted lexicographically by ``(v0, v1)`` with ``v0 < v1``.
    * Faces are counter-clockwise seen from outside; a vertex's one-ring is ordered
      counter-clockwise around the outward normal (right-hand rule). In a face with corners
      ``(..., p, v, n, ...)`` the ring of ``v`` visits ``n`` then ``p``.
"""

from __future__ import annotations

import dataclasses

import igl
import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from jaxrtg.mesh.corners import _as_faces, _Corners, _corners, _is_triangles
from jaxrtg.mesh.rings import OneRings, one_rings  # noqa: F401  (part of this module's API)


# ----------------------------------------------------------------------------------------------
# Edges
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Edges:
    """Unique undirected edges and their incident faces.

    Attributes:
        vertices: (E, 2) int32 endpoints, ``v0 < v1``, rows sorted lexicographically.
        faces: (E, 2) int32 the first two incident faces (ascending face order); -1 when the edge
            has a single face. Non-manifold edges (more than two faces) list the first two and
            are flagged in ``nonmanifold``.
        face_edges: (F, k) int32 edge index of face side ``i`` (corner i -> corner i+1); -1 in
            padding slots of polygon faces.
        count: (E,) int32 number of incident face sides.
        boundary: (E,) bool, ``count == 1``.
        nonmanifold: (E,) bool, ``count > 2``.

    Example:
        >>> from jaxrtg.mesh import tetrahedron
        >>> e = edges(tetrahedron().faces)
        >>> len(e.vertices), int(e.boundary.sum())
        (6, 0)
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_edges: np.ndarray
    count: np.ndarray
    boundary: np.ndarray
    nonmanifold: np.ndarray

    @property
    def num_edges(self) -> int:
        return int(len(self.vertices))


def _edge_ids_numpy(c: _Corners, nv: int) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.minimum(c.vertex, c.next), np.maximum(c.vertex, c.next)
    keys, inv = np.unique(lo * max(nv, 1) + hi, return_inverse=True)
    uv = np.stack([keys // max(nv, 1), keys % max(nv, 1)], axis=1)
    return uv, inv.reshape(-1)


def _edge_ids_igl(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """libigl's unique edges, renumbered into the lexicographic order of the NumPy path."""
    nf = len(f)
    _, ue, emap = igl.unique_edge_map(f.astype(np.int64))[:3]
    ue = np.sort(ue, axis=1)
    order = np.lexsort((ue[:, 1], ue[:, 0]))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    # libigl's directed edge f + F*c is the side opposite corner c; side i (corner i -> i+1) is
    # opposite corner (i + 2) % 3.
    opposite = np.array([2, 0, 1])
    ids = rank[emap[np.arange(nf)[:, None] + nf * opposite[None, :]]]
    return ue[order], ids.reshape(-1)


def edges(faces, face_sizes=None, *, _backend: str = "auto") -> Edges:
    """Unique edges, edge-face adjacency and face-to-edge map.

    A degenerate side whose two corners are the same vertex (a face that repeats an index, see
    :func:`jaxrtg.mesh.validate`) is not an edge: its ``face_edges`` entry is -1.

    Args:
        faces: (F, k) int32 faces (or a Mesh).
        face_sizes: (F,) int32 for -1 padded polygon faces.

    Returns:
        :class:`Edges`.
    """
    f, s, nv = _as_faces(faces, face_sizes)
    c = _corners(f, s)
    real = c.vertex != c.next
    if _backend == "igl" or (_backend == "auto" and _is_triangles(f, s) and real.all()):
        uv, eid = _edge_ids_igl(f)
    else:
        uv, eid = _edge_ids_numpy(_Corners(*(getattr(c, k)[real] for k in _Corners.__dataclass_fields__)), nv)
    face, slot = c.face[real], c.slot[real]
    ne = len(uv)
    count = np.bincount(eid, minlength=ne)
    order = np.argsort(eid, kind="stable")  # face-major within each edge: ascending faces
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    inc = np.full((ne, 2), -1, dtype=np.int32)
    if ne:
        inc[:, 0] = face[order[start]]
        two = count >= 2
        inc[two, 1] = face[order[start[two] + 1]]
    face_edges = np.full(f.shape, -1, dtype=np.int32)
    face_edges[face, slot] = eid
    return Edges(vertices=uv.astype(np.int32), faces=inc, face_edges=face_edges,
                 count=count.astype(np.int32), boundary=count == 1, nonmanifold=count > 2)


# ----------------------------------------------------------------------------------------------
# Vertex-face incidence, valences, boundaries, components
# ----------------------------------------------------------------------------------------------

def vertex_faces(faces, face_sizes=None, *, num_vertices: int | None = None,
                 _backend: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Faces incident to each vertex, CSR, ascending face index (no orientation needed).

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).
        num_vertices: V (None: one more than the largest index).

    Returns:
        offsets: (V + 1,) int64.
        faces: (sum,) int32; the faces of ``v`` are ``faces[offsets[v]:offsets[v + 1]]``. A face
            that uses a vertex twice is listed twice.
    """
    f, s, nv = _as_faces(faces, face_sizes, num_vertices)
    if _backend == "igl" or (_backend == "auto" and _is_triangles(f, s)):
        vf, ni = igl.vertex_triangle_adjacency(f.astype(np.int64), nv)
        return ni.astype(np.int64), vf.astype(np.int32)
    c = _corners(f, s)
    order = np.argsort(c.vertex, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(np.bincount(c.vertex, minlength=nv))]).astype(np.int64)
    return offsets, c.face[order].astype(np.int32)


def valences(faces, face_sizes=None, *, num_vertices: int | None = None) -> np.ndarray:
    """(V,) int32 number of distinct edge-neighbours of every vertex (0 when unused).

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).
        num_vertices: V (None: one more than the largest index).
    """
    f, s, nv = _as_faces(faces, face_sizes, num_vertices)
    e = edges(f, s)
    return np.bincount(e.vertices.reshape(-1), minlength=nv).astype(np.int32)


def boundary_vertices(faces, face_sizes=None, *, num_vertices: int | None = None) -> np.ndarray:
    """(V,) bool: the vertex is an endpoint of a boundary edge (an edge with one face).

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).
        num_vertices: V (None: one more than the largest index).
    """
    f, s, nv = _as_faces(faces, face_sizes, num_vertices)
    e = edges(f, s)
    out = np.zeros(nv, bool)
    out[e.vertices[e.boundary].reshape(-1)] = True
    return out


def extraordinary_vertices(faces, face_sizes=None, *, num_vertices: int | None = None) -> np.ndarray:
    """Vertices whose valence is not the regular one: sorted (n,) int32 indices.

    Regular valence: 6 interior / 4 boundary for pure triangle meshes, 4 interior / 3 boundary
    for quad and mixed meshes. Vertices no face uses are never extraordinary (a vertex used only
    by degenerate sides has valence 0 and is). Split the result with
    :func:`boundary_vertices`.

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).
        num_vertices: V (None: one more than the largest index).
    """
    f, s, nv = _as_faces(faces, face_sizes, num_vertices)
    val = valences(f, s, num_vertices=nv)
    bnd = boundary_vertices(f, s, num_vertices=nv)
    tri = bool(np.all(s == 3))
    regular = np.where(bnd, 4 if tri else 3, 6 if tri else 4)
    used = np.zeros(nv, bool)
    used[_corners(f, s).vertex] = True
    return np.flatnonzero(used & (val != regular)).astype(np.int32)


def boundary_loops(faces, face_sizes=None) -> list[np.ndarray]:
    """Closed boundary loops, each following the face orientation (boundary on the right of
    the outward normal's CCW sense, as ``igl.boundary_loop``), starting at its smallest vertex;
    loops sorted by that vertex.

    At a non-manifold boundary vertex (more than one outgoing boundary edge) the walk takes the
    smallest unused outgoing edge, so every boundary edge is in exactly one loop. Where the
    orientation is inconsistent a walk can get stuck; it is then returned as an open chain
    (not rotated) that ends at its last vertex, so its edges are its consecutive pairs.

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).

    Returns:
        list of (n_i,) int32 vertex loops.
    """
    f, s, _ = _as_faces(faces, face_sizes)
    c = _corners(f, s)
    e = edges(f, s)
    eid = e.face_edges[c.face, c.slot]
    on = (eid >= 0) & e.boundary[np.maximum(eid, 0)]
    start, end = c.vertex[on], c.next[on]
    order = np.lexsort((end, start))
    start, end = start[order], end[order]
    used = np.zeros(len(start), bool)
    first_out = {}
    for i in range(len(start) - 1, -1, -1):
        first_out[int(start[i])] = i
    loops = []
    for i0 in range(len(start)):
        if used[i0]:
            continue
        loop, i, closed = [], i0, False
        while True:
            used[i] = True
            loop.append(int(start[i]))
            if end[i] == start[i0]:
                closed = True
                break
            j = first_out.get(int(end[i]), len(start))
            while j < len(start) and start[j] == end[i] and used[j]:
                j += 1
            if j >= len(start) or start[j] != end[i]:
                loop.append(int(end[i]))  # an open chain ends at its last vertex
                break
            i = j
        loop = np.asarray(loop, np.int32)
        loops.append(np.roll(loop, -int(np.argmin(loop))) if closed else loop)
    return sorted(loops, key=lambda lp: int(lp[0]))


def connected_components(faces, face_sizes=None, *, _backend: str = "auto") -> tuple[np.ndarray, int]:
    """Faces connected through shared vertices (two faces touching at one vertex are one
    component, as in ``igl.vertex_components``).

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).

    Returns:
        labels: (F,) int32 component of every face, numbered in order of first appearance.
        count: number of components.
    """
    f, s, nv = _as_faces(faces, face_sizes)
    if len(f) == 0:
        return np.zeros(0, np.int32), 0
    if _backend == "igl" or (_backend == "auto" and _is_triangles(f, s)):
        labels = igl.vertex_components(f.astype(np.int64))[f[:, 0]]
    else:
        c = _corners(f, s)
        # Bipartite face-vertex graph: faces 0..F-1, vertices F..F+V-1.
        n = len(f) + nv
        adj = scipy.sparse.coo_matrix((np.ones(len(c.face)), (c.face, len(f) + c.vertex)), shape=(n, n))
        _, labels = scipy.sparse.csgraph.connected_components(adj, directed=False)
        labels = labels[: len(f)]
    _, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inv.reshape(-1)].astype(np.int32), int(len(first))


def nonmanifold_vertices(faces, face_sizes=None) -> np.ndarray:
    """Vertices whose incident faces do not form a single fan: sorted (n,) int32 indices.

    Tolerant counterpart of the check in :func:`one_rings` (it never raises): the corners at a
    vertex are linked when they share an edge there; a vertex is non-manifold when its corners
    fall into more than one linked group (a bow-tie) or it ends a non-manifold edge.

    Args:
        faces, face_sizes: (F, k) int32 faces (or a Mesh); (F,) int32 corner counts for -1
            padded polygons (None: every face has k corners).
    """
    f, s, nv = _as_faces(faces, face_sizes)
    c = _corners(f, s)
    h = len(c.vertex)
    if h == 0:
        return np.zeros(0, np.int32)
    # Key of the undirected edge (v, x) seen from v, for x = next and x = prev.
    keys = np.concatenate([c.vertex * nv + c.next, c.vertex * nv + c.prev])
    node = np.concatenate([np.arange(h), np.arange(h)])
    real = np.concatenate([c.vertex != c.next, c.vertex != c.prev])
    keys, node = keys[real], node[real]
    order = np.argsort(keys, kind="stable")
    same = keys[order][1:] == keys[order][:-1]
    a, b = node[order][:-1][same], node[order][1:][same]
    adj = scipy.sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(h, h))
    _, label = scipy.sparse.csgraph.connected_components(adj, directed=False)
    pairs = np.unique(np.stack([c.vertex, label], 1), axis=0)
    bad = np.bincount(pairs[:, 0], minlength=nv) > 1
    e = edges(f, s)
    bad[e.vertices[e.nonmanifold].reshape(-1)] = True
    return np.flatnonzero(bad).astype(np.int32)
