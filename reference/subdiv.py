"""Plain NumPy Loop subdivision, written from the rules (the reference for ``jaxrtg.subdiv``).

Independent of libigl and of the basis function tables: every level is one explicit application
of Loop's masks to a triangle mesh, and :func:`limit_masks` pushes vertices to the limit surface
with the eigen-analysis masks. Nothing here imports JAX.

Rules (Loop 1987; Warren's simplification; Hoppe et al. 1994 for boundaries):

- interior edge point (a, b; opposite c, d): 3/8 (a + b) + 1/8 (c + d)
- boundary edge point: 1/2 (a + b)
- interior vertex of valence n: (1 - n beta) v + beta * sum(neighbours), with
  ``beta="warren"``: 3/16 if n == 3 else 3/(8n), or ``beta="loop"``: (5/8 - (3/8 + cos(2 pi/n)/4)^2)/n
- boundary vertex: 3/4 v + 1/8 (b0 + b1), b0, b1 its two boundary neighbours; with
  ``boundary="corner"`` a boundary vertex with only two neighbours (one face) stays where it is.

Example:
    >>> import numpy as np
    >>> from reference.subdiv import loop
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]); F = np.array([[0, 1, 2]])
    >>> V1, F1 = loop(V, F, 1)
    >>> V1.shape, F1.shape
    ((6, 3), (4, 3))
"""

from __future__ import annotations

import math

import numpy as np


def beta_weight(n: int, beta: str = "warren") -> float:
    """Neighbour weight of Loop's interior vertex rule for valence ``n``."""
    if beta == "warren":
        return 3.0 / 16.0 if n == 3 else 3.0 / (8.0 * n)
    if beta == "loop":
        return (5.0 / 8.0 - (3.0 / 8.0 + math.cos(2.0 * math.pi / n) / 4.0) ** 2) / n
    raise ValueError(f"unknown beta {beta!r}")


def _edges(faces: np.ndarray):
    """Unique undirected edges, the edge of each face corner (i -> i+1), and faces per edge."""
    f = np.asarray(faces)
    half = np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)
    keys = np.sort(half, axis=1)
    edges, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    return edges, inverse.reshape(-1, 3), counts


def step(vertices: np.ndarray, faces: np.ndarray, *, beta: str = "warren",
         boundary: str = "edge") -> tuple[np.ndarray, np.ndarray]:
    """One Loop step. Returns (vertices (V+E, 3), faces (4F, 3)); old vertices come first."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    nv = len(V)
    edges, face_edge, counts = _edges(F)
    ne = len(edges)

    # Edge points: sum the opposite vertex of every face on the edge.
    opposite_sum = np.zeros((ne, 3))
    np.add.at(opposite_sum, face_edge.ravel(), V[np.roll(F, -2, axis=1).ravel()])
    is_boundary_edge = counts == 1
    edge_points = np.where(is_boundary_edge[:, None],
                           0.5 * (V[edges[:, 0]] + V[edges[:, 1]]),
                           0.375 * (V[edges[:, 0]] + V[edges[:, 1]]) + 0.125 * opposite_sum)

    # Vertex points: valence and neighbour sums over all edges, and over boundary edges only.
    valence = np.bincount(edges.ravel(), minlength=nv)
    nbr_sum = np.zeros((nv, 3))
    np.add.at(nbr_sum, edges[:, 0], V[edges[:, 1]])
    np.add.at(nbr_sum, edges[:, 1], V[edges[:, 0]])
    bedges = edges[is_boundary_edge]
    bcount = np.bincount(bedges.ravel(), minlength=nv)
    bsum = np.zeros((nv, 3))
    np.add.at(bsum, bedges[:, 0], V[bedges[:, 1]])
    np.add.at(bsum, bedges[:, 1], V[bedges[:, 0]])

    new_v = V.copy()
    for v in range(nv):
        n = valence[v]
        if n == 0:
            continue
        if bcount[v] > 0:
            if boundary == "corner" and n == 2:
                continue
            new_v[v] = 0.75 * V[v] + 0.125 * bsum[v]
        else:
            b = beta_weight(int(n), beta)
            new_v[v] = (1.0 - n * b) * V[v] + b * nbr_sum[v]

    e = nv + face_edge  # e[:, i] is the point on edge (f[i], f[i+1])
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    faces1 = np.concatenate([
        np.stack([a, e[:, 0], e[:, 2]], 1),
        np.stack([b, e[:, 1], e[:, 0]], 1),
        np.stack([c, e[:, 2], e[:, 1]], 1),
        np.stack([e[:, 0], e[:, 1], e[:, 2]], 1),
    ])
    return np.concatenate([new_v, edge_points]), faces1


def _rings(faces: np.ndarray, nv: int) -> list[list[int]]:
    """Counter-clockwise neighbour list of each vertex; boundary rings start and end on the
    boundary."""
    nxt: dict[tuple[int, int], int] = {}  # (v, a) -> b for face (v, a, b) in CCW order
    for f in np.asarray(faces):
        for i in range(3):
            nxt[(int(f[i]), int(f[(i + 1) % 3]))] = int(f[(i + 2) % 3])
    out_of: dict[int, list[int]] = {v: [] for v in range(nv)}
    for (v, a) in nxt:
        out_of[v].append(a)
    rings = []
    for v in range(nv):
        starts = out_of[v]
        if not starts:
            rings.append([])
            continue
        # A boundary ring starts at a neighbour a with no face (a, v, .) (edge a-v has one face).
        start = next((a for a in starts if (a, v) not in nxt), starts[0])
        ring, a = [start], start
        while (v, a) in nxt:
            a = nxt[(v, a)]
            if a == start:
                break
            ring.append(a)
        rings.append(ring)
    return rings


def limit_masks(vertices: np.ndarray, faces: np.ndarray, *, beta: str = "warren",
                boundary: str = "edge") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Limit positions and two limit tangents of every vertex of a Loop control mesh.

    Interior vertex of valence n (CCW ring v_0..v_{n-1}): position (1 - n chi) v + chi sum v_i with
    chi = 1 / (n + 3 / (8 beta)); tangents sum cos(2 pi i / n) v_i and sum sin(2 pi i / n) v_i.
    Boundary vertex (ring v_0..v_k, v_0 and v_k on the boundary): position 2/3 v + 1/6 (v_0 + v_k);
    tangent along the boundary v_0 - v_k; tangent across (Hoppe et al. 1994), oriented into the
    surface: k = 1: v_0 + v_1 - 2 v; k = 2: v_1 - v; k >= 3:
    -(sin t (v_0 + v_k) + (2 cos t - 2) sum_{i=1}^{k-1} sin(i t) v_i), t = pi / k.
    A pinned corner (``boundary="corner"``, two neighbours) stays put; its tangents are the chords
    v_0 - v and v_1 - v (the surface has a corner there).
    ``cross(t1, t2)`` points to the side the faces' CCW order points to.

    Returns (positions (V, 3), t1 (V, 3), t2 (V, 3)), float64.
    """
    V = np.asarray(vertices, np.float64)
    rings = _rings(faces, len(V))
    pos, t1, t2 = V.copy(), np.zeros_like(V), np.zeros_like(V)
    nxt_pairs = {(int(f[i]), int(f[(i + 1) % 3])) for f in np.asarray(faces) for i in range(3)}
    for v, ring in enumerate(rings):
        if not ring:
            continue
        closed = (ring[0], v) in nxt_pairs
        r = V[ring]
        if closed:
            n = len(ring)
            b = beta_weight(n, beta)
            chi = 1.0 / (n + 3.0 / (8.0 * b))
            pos[v] = (1 - n * chi) * V[v] + chi * r.sum(0)
            ang = 2 * np.pi * np.arange(n) / n
            t1[v] = np.cos(ang) @ r
            t2[v] = np.sin(ang) @ r
            continue
        k = len(ring) - 1
        if boundary == "corner" and k == 1:
            t1[v], t2[v] = r[0] - V[v], r[1] - V[v]
            continue
        pos[v] = 2.0 / 3.0 * V[v] + (r[0] + r[-1]) / 6.0
        t1[v] = r[0] - r[-1]
        if k == 1:
            t2[v] = r[0] + r[1] - 2 * V[v]
        elif k == 2:
            t2[v] = r[1] - V[v]
        else:
            t = np.pi / k
            inner = np.sin(t * np.arange(1, k)) @ r[1:-1]
            t2[v] = -(np.sin(t) * (r[0] + r[-1]) + (2 * np.cos(t) - 2) * inner)
    return pos, t1, t2


def loop(vertices, faces, level: int, *, beta: str = "warren", boundary: str = "edge",
         limit: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``level`` recursive Loop steps of a triangle mesh; optionally push the result to the limit.

    Args:
        vertices: (V, 3) float positions.
        faces: (F, 3) int triangles, consistently oriented.
        level: number of steps (>= 0).
        beta: ``"warren"`` (libigl) or ``"loop"`` (Loop's original, OpenSubdiv).
        boundary: ``"edge"`` (boundary curves are cubic B-splines) or ``"corner"`` (boundary
            vertices with two neighbours are pinned).
        limit: apply the limit position masks after the last step.

    Returns:
        (vertices (V_L, 3) float64, faces (F * 4**level, 3) int64).
    """
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    for _ in range(level):
        V, F = step(V, F, beta=beta, boundary=boundary)
    if limit:
        V = limit_masks(V, F, beta=beta, boundary=boundary)[0]
    return V, F
