"""Plain NumPy subdivision surfaces written from OpenSubdiv's rules: the twin of ``jaxrtg.subdiv``.

``plan(faces, *, level, scheme, ...)`` and ``evaluate(plan, vertices)`` have the fast path's
signatures and return a :class:`Plan` (``faces``, ``num_vertices``, ...) and a
:class:`Subdivided` (``positions``, ``normals``), but everything is done the slow, readable way:
every level is one explicit refinement of a mesh held in Python lists, each new vertex a
dictionary of weights computed by a per-element loop from the masks, and the levels' weights
are composed into one sparse matrix (the steps and limit masks are in
:mod:`reference.subdiv_rules`). Nothing here imports ``jaxrtg.subdiv``; only
``jaxrtg.errors`` for the error type.

Vertex and face order are OpenSubdiv's uniform refinement (``Far::TopologyRefiner``): at each
level the children of the vertices come first (in vertex order), then the face points
(catmark, bilinear), then the edge points, in edge order; edges are numbered as they are first
met (faces in order, sides in order); the children of a face are consecutive. Unlike the fast
path, every refined vertex is kept (vertices of hole faces and unused input vertices too), so
``evaluate(...).positions`` equals OpenSubdiv's refined vertices index for index.

Rules (OpenSubdiv 3.5, ``Sdc``; see ``docs/subdivision.md``):

- vertex rule: corner if the vertex's sharpness > 0 or more than two incident edges are sharp,
  else smooth / dart / crease for 0 / 1 / 2 sharp edges; boundary edges are infinitely sharp;
- face point: average of the face's vertices;
- edge point: smooth (catmark: 1/4 per end and per new face point; loop: 3/8 per end, 1/8 per
  opposite vertex), crease (1/2, 1/2), or for a crease that decays in this step ``s`` crease +
  ``(1 - s)`` smooth with ``s`` its sharpness;
- vertex point: smooth (catmark (n-2)/n v + 1/n^2 per neighbour and per face point; loop
  (1 - n beta) v + beta per neighbour), crease (3/4 v + 1/8 per crease neighbour) or corner (v),
  blended by OpenSubdiv's fractional weight when the rule changes in this step;
- sharpness: float32, decremented by 1 per level (uniform) or by Chaikin's rule.

Example:
    >>> import numpy as np
    >>> from reference.subdiv import plan, evaluate
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    >>> p = plan([[0, 1, 2, 3]], level=1, scheme="catmark")
    >>> evaluate(p, V).positions.shape, p.faces.shape
    ((9, 3), (4, 4))
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from jaxrtg.errors import InputError
from reference.subdiv_rules import INF, Mesh, limit_rows, refine


class Subdivided(NamedTuple):
    """``positions`` (N, 3) float64 and unit ``normals`` (N, 3) float64 (or (T, N, 3))."""

    positions: np.ndarray
    normals: np.ndarray


def _matrix(rows: list[dict], ncols: int) -> sp.csr_matrix:
    r = [i for i, row in enumerate(rows) for _ in row]
    c = [u for row in rows for u in row]
    w = [x for row in rows for x in row.values()]
    return sp.csr_matrix((w, (r, c)), shape=(len(rows), ncols))


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """The reference's plan: the composed weights of every refined vertex.

    Attributes:
        level, scheme, limit, normals: the options.
        num_input_vertices: V0.
        num_vertices: N, every level-L vertex (OpenSubdiv's order).
        faces: (F, d) int64 level-L faces that are not holes (OpenSubdiv's order).
        matrix: (N, V0) scipy CSR: level-L points (or limit points) over the control points.
        shading: (N, V_k) CSR from the level-k vertices (k = ``shading_level``) to level L,
            applied to level-k vertex normals; tangents: two (N, V0) CSR or None.
        coarse: (V_k, V0) CSR; coarse_faces: level-k faces (list of lists).
    """

    level: int
    scheme: str
    limit: bool
    normals: str
    num_input_vertices: int
    num_vertices: int
    faces: np.ndarray
    matrix: sp.csr_matrix
    shading: sp.csr_matrix
    tangents: tuple | None
    coarse: sp.csr_matrix
    coarse_faces: list
    shading_level: int


def plan(faces, *, level: int, scheme: str = "loop", boundary: str | None = None, creases=None,
         corners=None, holes=None, crease_method: str | None = None,
         smooth_triangles: bool | None = None, beta: str | None = None, limit: bool = False,
         normals: str = "shading", num_vertices: int | None = None, cache_dir=None) -> Plan:
    """The reference plan; the arguments are :func:`jaxrtg.subdiv.plan`'s (``cache_dir`` is
    accepted and ignored; a Mesh gives its faces and tags; hole, boundary and option tags as
    :func:`jaxrtg.subdiv.tag_options`)."""
    if hasattr(faces, "faces") and hasattr(faces, "vertices"):   # a Mesh
        mesh = faces
        num_vertices = mesh.num_vertices if num_vertices is None else num_vertices
        faces = [list(map(int, f[:n])) for f, n in zip(mesh.faces, mesh.face_sizes)]
        if creases is None and len(mesh.creases):
            creases = (mesh.creases, mesh.crease_sharpness)
        if corners is None and len(mesh.corners):
            corners = (mesh.corners, mesh.corner_sharpness)
        for name, ints, _, strings in mesh.tags:
            if name == "hole" and holes is None:
                holes = list(ints)
            elif name == "interpolateboundary" and boundary is None:
                boundary = {0: "none", 1: "edgecorner", 2: "edge"}[ints[0]]
            elif name == "creasemethod" and crease_method is None:
                crease_method = "chaikin" if strings[0] == "chaikin" else "uniform"
            elif name == "smoothtriangles" and smooth_triangles is None:
                smooth_triangles = strings[0] == "smooth"
    boundary = {"corner": "edgecorner", None: "edge"}.get(boundary, boundary)
    crease_method = crease_method or "uniform"
    beta = beta or ("warren" if scheme == "loop" else "loop")
    if scheme not in ("loop", "catmark", "bilinear") or boundary not in ("edge", "edgecorner", "none") \
            or crease_method not in ("uniform", "chaikin") or normals not in ("shading", "limit", "none") \
            or beta not in ("warren", "loop"):
        raise InputError("unknown option")
    if not isinstance(level, (int, np.integer)) or isinstance(level, bool) or level < 1:
        raise InputError(f"level must be an integer >= 1, got {level!r}")
    polys = [[int(v) for v in f if v >= 0] for f in np.asarray(faces, dtype=object).tolist()] \
        if not isinstance(faces, list) else [[int(v) for v in f if v >= 0] for f in faces]
    nv = max(max(f) for f in polys) + 1 if num_vertices is None else int(num_vertices)
    if scheme == "loop" and any(len(f) != 3 for f in polys):
        raise InputError("scheme 'loop' needs triangles")
    esharp = {}
    if creases is not None:
        pairs, s = creases
        s = np.broadcast_to(np.asarray(s, np.float64), (len(pairs),))
        for (a, b), x in zip(np.asarray(pairs).tolist(), s):
            esharp[(min(a, b), max(a, b))] = max(x, 0.0)
    vsharp = [0.0] * nv
    if corners is not None:
        vs, s = corners
        s = np.broadcast_to(np.asarray(s, np.float64), (len(vs),))
        for v, x in zip(np.asarray(vs).tolist(), s):
            vsharp[v] = x
    hole = [False] * len(polys)
    for f in (holes if holes is not None else []):
        hole[int(f)] = True
    m = Mesh(nv, polys, esharp, vsharp, hole)
    if boundary == "edgecorner":
        for v in range(nv):
            if len(m.vertex_faces[v]) == 1 and len(m.vertex_edges[v]) == 2:
                m.vsharp[v] = INF
    if boundary == "none":
        for v in range(nv):
            soft = any(len(m.edge_faces[e]) == 1 and esharp.get(m.edges_key(e), 0) < 10
                       for e in m.vertex_edges[v])
            if soft:
                for f in m.vertex_faces[v]:
                    m.hole[f] = True
    M = sp.identity(nv, format="csr")
    coarse, coarse_mesh, k = None, None, None
    for step in range(level):
        m, rows = refine(m, scheme, crease_method, bool(smooth_triangles) and step == 0, beta)
        M = (_matrix(rows, M.shape[0]) @ M).tocsr()
        semi = crease_method == "chaikin" and any(0 < s < INF for s in m.esharp)
        if coarse is None and not semi:
            coarse, coarse_mesh, k = M, m, step + 1
    if coarse is None:
        coarse, coarse_mesh, k = M, m, level
    pos, t1, t2 = limit_rows(m, scheme, beta)
    P = (_matrix(pos, m.nv) @ M).tocsr() if limit else M
    # Shading: the weights from level k to level L, applied to level-k normals.
    fine_from_coarse = _refine_from(coarse_mesh, level - k, scheme, crease_method, beta)
    tangents = None
    if normals == "limit":
        tangents = ((_matrix(t1, m.nv) @ M).tocsr(), (_matrix(t2, m.nv) @ M).tocsr())
    out_faces = np.array([f for f, h in zip(m.faces, m.hole) if not h], np.int64)
    return Plan(level=int(level), scheme=scheme, limit=bool(limit), normals=normals,
                num_input_vertices=nv, num_vertices=m.nv, faces=out_faces, matrix=P,
                shading=fine_from_coarse, tangents=tangents,
                coarse=coarse, coarse_faces=coarse_mesh.faces, shading_level=k)


def _refine_from(m: Mesh, steps: int, scheme, method, beta) -> sp.csr_matrix:
    M = sp.identity(m.nv, format="csr")
    for _ in range(steps):
        m, rows = refine(m, scheme, method, False, beta)
        M = (_matrix(rows, M.shape[0]) @ M).tocsr()
    return M


def _unit(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def evaluate(plan: Plan, vertices) -> Subdivided:
    """Positions and unit normals of ``vertices`` (V0, 3) or (T, V0, 3), float64, every refined
    vertex (OpenSubdiv's order)."""
    V = np.asarray(vertices, np.float64)
    if V.ndim == 3:
        outs = [evaluate(plan, v) for v in V]
        normals = None if plan.normals == "none" else np.stack([o.normals for o in outs])
        return Subdivided(np.stack([o.positions for o in outs]), normals)
    P = plan.matrix @ V
    if plan.normals == "none":
        return Subdivided(P, None)
    if plan.normals == "limit":
        N = np.cross(plan.tangents[0] @ V, plan.tangents[1] @ V)
    else:
        C = plan.coarse @ V
        n = np.zeros_like(C)
        for f in plan.coarse_faces:
            q = C[f]
            fn = np.cross(q[1] - q[0], q[2] - q[0]) if len(f) == 3 else np.cross(q[2] - q[0], q[3] - q[1])
            n[f] += fn / max(np.abs(C).max(), 1e-300)
        N = plan.shading @ _unit(n)
    return Subdivided(P, _unit(N))
