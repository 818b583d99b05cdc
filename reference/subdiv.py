"""Plain NumPy subdivision surfaces written from OpenSubdiv's rules: the twin of ``jaxrtg.subdiv``.

``plan(faces, *, level, scheme, ...)`` and ``evaluate(plan, vertices)`` have the fast path's
signatures and return a :class:`Plan` (``faces``, ``num_vertices``, ...) and a
:class:`Subdivided` (``positions``, ``normals``), but everything is done the slow, readable way:
every level is one explicit refinement of a mesh held in Python lists, each new vertex a
dictionary of weights computed by a per-element loop from the masks, and the levels' weights
are composed into one sparse matrix. Nothing here imports ``jaxrtg.subdiv``; only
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
import math
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from jaxrtg.errors import InputError

INF = np.float32(10.0)
SMOOTH, DART, CREASE, CORNER = "smooth", "dart", "crease", "corner"


class Subdivided(NamedTuple):
    """``positions`` (N, 3) float64 and unit ``normals`` (N, 3) float64 (or (T, N, 3))."""

    positions: np.ndarray
    normals: np.ndarray


def f32(x) -> np.float32:
    return np.float32(x)


def decrement(s: np.float32) -> np.float32:
    if s <= 0:
        return f32(0)
    if s >= INF:
        return INF
    return f32(s - f32(1)) if s > 1 else f32(0)


class Mesh:
    """One level: faces, edges in creation order, sharpness (float32), holes."""

    def __init__(self, nv: int, faces: list[list[int]], esharp: dict, vsharp: list, holes: list[bool]):
        self.nv = nv
        self.faces = faces
        self.hole = holes
        self.edges: list[tuple[int, int]] = []
        self.edge_id: dict[tuple[int, int], int] = {}
        self.edge_faces: list[list[int]] = []
        self.face_edges: list[list[int]] = []
        for f, face in enumerate(faces):
            ids = []
            for i in range(len(face)):
                a, b = face[i], face[(i + 1) % len(face)]
                k = (min(a, b), max(a, b))
                if k not in self.edge_id:
                    self.edge_id[k] = len(self.edges)
                    self.edges.append((a, b))
                    self.edge_faces.append([])
                e = self.edge_id[k]
                self.edge_faces[e].append(f)
                ids.append(e)
            self.face_edges.append(ids)
        self.esharp = [INF if len(self.edge_faces[e]) == 1 else f32(esharp.get(self.edges_key(e), 0))
                       for e in range(len(self.edges))]
        self.vsharp = [f32(s) for s in vsharp]
        self.vertex_edges: list[list[int]] = [[] for _ in range(nv)]
        for e, (a, b) in enumerate(self.edges):
            self.vertex_edges[a].append(e)
            self.vertex_edges[b].append(e)
        self.vertex_faces: list[list[int]] = [[] for _ in range(nv)]
        for f, face in enumerate(faces):
            for v in face:
                self.vertex_faces[v].append(f)

    def edges_key(self, e: int) -> tuple[int, int]:
        a, b = self.edges[e]
        return (min(a, b), max(a, b))

    def other(self, e: int, v: int) -> int:
        a, b = self.edges[e]
        return b if a == v else a

    def rule(self, v: int, vs=None, es=None) -> str:
        """The vertex's rule from its sharpness and its edges' (defaults: this level's)."""
        vs = self.vsharp[v] if vs is None else vs
        es = [self.esharp[e] for e in self.vertex_edges[v]] if es is None else es
        if not self.vertex_edges[v]:
            return CORNER
        sharp = sum(1 for s in es if s > 0)
        if vs > 0 or sharp > 2:
            return CORNER
        return [SMOOTH, DART, CREASE][sharp]


def child_edge_sharpness(m: Mesh, e: int, v: int, method: str) -> np.float32:
    """Sharpness of the child of edge ``e`` at its end ``v`` (OpenSubdiv's
    ``SubdivideEdgeSharpnessAtVertex``)."""
    s = m.esharp[e]
    if method == "uniform" or len(m.vertex_edges[v]) < 2:
        return decrement(s)
    if s <= 0:
        return f32(0)
    if s >= INF:
        return INF
    total, count = f32(0), 0
    for e2 in m.vertex_edges[v]:
        s2 = m.esharp[e2]
        if 0 < s2 < INF:
            total = f32(total + s2)
            count += 1
    if count > 1:
        avg = f32(f32(total - s) / f32(count - 1))
        s = f32(f32(f32(0.75) * s) + f32(f32(0.25) * avg))
    s = f32(s - f32(1))
    return s if s > 0 else f32(0)


def beta_weight(n: int, beta: str) -> float:
    """Loop's neighbour weight of an interior vertex of valence n."""
    if beta == "warren":
        return 3.0 / 16.0 if n == 3 else 3.0 / (8.0 * n)
    if n == 6:
        return 0.0625
    b = 0.25 * math.cos(2.0 * math.pi / n) + 0.375
    return (0.625 - b * b) / n


def fractional_weight(pv, cv, ps: list, cs: list, method: str) -> float:
    """OpenSubdiv's ``ComputeFractionalWeightAtVertex`` (float32 sums)."""
    total, count = f32(0), 0
    if pv > 0 and cv <= 0:
        total, count = f32(pv), 1
    for p, c in zip(ps, cs):
        if (method == "uniform" and 0 < p <= 1) or (method == "chaikin" and p > 0 and c <= 0):
            total = f32(total + p)
            count += 1
    if count == 0:
        return 0.0
    return float(min(f32(total / f32(count)), f32(1)))


def refine(m: Mesh, scheme: str, method: str, smooth_tris: bool, beta: str):
    """One level: (child Mesh, rows: list of {parent vertex: weight} per child vertex)."""
    V, F, E = m.nv, len(m.faces), len(m.edges)
    loop = scheme == "loop"
    fp0 = V
    ep0 = V if loop else V + F
    rows: list[dict] = [dict() for _ in range(ep0 + E)]

    def add(row, v, w):
        row[v] = row.get(v, 0.0) + w

    def add_face_point(row, f, w):
        for u in m.faces[f]:
            add(row, u, w / len(m.faces[f]))

    # Child sharpness.
    ces = {}
    for e, (a, b) in enumerate(m.edges):
        ces[(e, a)] = child_edge_sharpness(m, e, a, method)
        ces[(e, b)] = child_edge_sharpness(m, e, b, method)
    cvs = [decrement(s) for s in m.vsharp]
    # Face points.
    if not loop:
        for f, face in enumerate(m.faces):
            add_face_point(rows[fp0 + f], f, 1.0)
    # Edge points.
    for e, (a, b) in enumerate(m.edges):
        row = rows[ep0 + e]
        if scheme == "bilinear":
            add(row, a, 0.5)
            add(row, b, 0.5)
            continue
        s = m.esharp[e]
        kids_sharp = int(ces[(e, a)] > 0) + int(ces[(e, b)] > 0)
        if s > 0 and kids_sharp == 2:
            add(row, a, 0.5)
            add(row, b, 0.5)
            continue
        faces = m.edge_faces[e]
        if loop:
            vw, fw = 0.375, 0.125
        else:
            vw, fw = 0.25, 0.25
            tri = [len(m.faces[f]) == 3 for f in faces]
            if smooth_tris and len(faces) == 2 and any(tri):
                fw = 0.5 * sum(0.470 if t else 0.25 for t in tri)
                vw = 0.5 * (1.0 - 2.0 * fw)
        blend = float(s) if s > 0 else 0.0          # a crease decaying to smooth in this step
        add(row, a, blend * 0.5 + (1 - blend) * vw)
        add(row, b, blend * 0.5 + (1 - blend) * vw)
        for f in faces:
            if loop:
                face = m.faces[f]
                add(row, next(u for u in face if u not in (a, b)), (1 - blend) * fw)
            else:
                add_face_point(row, f, (1 - blend) * fw)
    # Vertex points.
    for v in range(V):
        row = rows[v]
        if scheme == "bilinear":
            add(row, v, 1.0)
            continue
        edges = m.vertex_edges[v]
        ps = [m.esharp[e] for e in edges]
        cs = [ces[(e, v)] for e in edges]
        prule = m.rule(v)
        crule = m.rule(v, cvs[v], cs)

        def mask(rule, sharp, coeff):
            n = len(edges)
            if rule in (SMOOTH, DART):
                if loop:
                    b = beta_weight(len(m.vertex_faces[v]), beta)
                    add(row, v, coeff * (1.0 - b * n))
                    for e in edges:
                        add(row, m.other(e, v), coeff * b)
                else:
                    add(row, v, coeff * (n - 2.0) / n)
                    for e in edges:
                        add(row, m.other(e, v), coeff / (n * n))
                    for f in m.vertex_faces[v]:
                        add_face_point(row, f, coeff / (n * n))
            elif rule == CREASE:
                add(row, v, coeff * 0.75)
                for e, s in zip(edges, sharp):
                    if s > 0:
                        add(row, m.other(e, v), coeff * 0.125)
            else:
                add(row, v, coeff)

        if prule in (SMOOTH, DART) or prule == crule:
            mask(prule, ps, 1.0)
        else:
            w = fractional_weight(m.vsharp[v], cvs[v], ps, cs, method)
            mask(prule, ps, w)
            mask(crule, cs, 1.0 - w)
    # Child faces (a face's children consecutive) and sharpness.
    faces, holes = [], []
    for f, face in enumerate(m.faces):
        n = len(face)
        ep = [ep0 + e for e in m.face_edges[f]]
        if loop:
            kids = [[face[i], ep[i], ep[i - 1]] for i in range(3)] + [[ep[0], ep[1], ep[2]]]
        else:
            kids = [[face[i], ep[i], fp0 + f, ep[i - 1]] for i in range(n)]
        faces += kids
        holes += [m.hole[f]] * len(kids)
    esharp = {}
    for e, (a, b) in enumerate(m.edges):
        for end in (a, b):
            k = (min(end, ep0 + e), max(end, ep0 + e))
            esharp[k] = ces[(e, end)]
    vsharp = cvs + [f32(0)] * (ep0 + E - V)
    return Mesh(ep0 + E, faces, esharp, vsharp, holes), rows


def _ccw(m: Mesh, v: int):
    """(edge neighbours, face-opposite vertices, closed) of v, counter-clockwise; face i lies
    between neighbour i and neighbour i + 1; an open star starts at a boundary edge."""
    corners = []
    for f in m.vertex_faces[v]:
        face = m.faces[f]
        i = face.index(v)
        corners.append((face[(i + 1) % len(face)], face[i - 1], face[(i + 2) % len(face)]))
    by_next = {c[0]: c for c in corners}
    prevs = {c[1] for c in corners}
    start = next((c for c in corners if c[0] not in prevs), None)
    closed = start is None
    c = corners[0] if closed else start
    nbrs, opp = [], []
    for _ in range(len(corners)):
        nbrs.append(c[0])
        opp.append(c[2])
        if c[1] not in by_next:
            nbrs.append(c[1])
            break
        c = by_next[c[1]]
        if c is start or (closed and c == corners[0]):
            break
    return nbrs, opp, closed


def limit_rows(m: Mesh, scheme: str, beta: str):
    """Limit position, tangent 1 and tangent 2 rows ({vertex: weight}) of every vertex."""
    pos, t1, t2 = [], [], []
    for v in range(m.nv):
        rule = m.rule(v)
        if not m.vertex_edges[v]:
            pos.append({v: 1.0}), t1.append({}), t2.append({})
            continue
        nbrs, opp, closed = _ccw(m, v)
        nf = len(m.vertex_faces[v])
        sharp = [m.esharp[m.edge_id[(min(v, u), max(v, u))]] > 0 for u in nbrs]
        p, a, b = {}, {}, {}

        def put(d, u, w):
            d[u] = d.get(u, 0.0) + w

        if scheme == "bilinear" or rule == CORNER or (rule in (SMOOTH, DART) and scheme == "catmark"
                                                      and nf == 2):
            put(p, v, 1.0)
            s = 3.0 if scheme == "loop" else 1.0
            put(a, v, -s), put(a, nbrs[0], s)
            put(b, v, -s), put(b, nbrs[min(1, len(nbrs) - 1)], s)
        elif rule in (SMOOTH, DART):
            n = nf
            if scheme == "loop":
                e = 1.0 / 12.0 if n == 6 else 1.0 / (n + 3.0 / (8.0 * beta_weight(n, beta)))
                put(p, v, 0.5 if n == 6 else 1.0 - e * n)
                for i, u in enumerate(nbrs):
                    put(p, u, e)
                    put(a, u, math.cos(2 * math.pi * i / n))
                    put(b, u, math.sin(2 * math.pi * i / n))
            else:
                fw = 1.0 / 36.0 if n == 4 else 1.0 / (n * (n + 5.0))
                ew = 1.0 / 9.0 if n == 4 else 4.0 * fw
                put(p, v, 4.0 / 9.0 if n == 4 else 1.0 - n * (ew + fw))
                th = 2 * math.pi / n
                lam = 5 / 16 + (math.cos(th) + math.cos(th / 2) * math.sqrt(2 * (9 + math.cos(th)))) / 16
                fs = 1.0 if n == 4 else 1.0 / (4 * lam - 1)
                for i in range(n):
                    put(p, nbrs[i], ew)
                    put(p, opp[i], fw)
                    c_prev, c_i, c_next = (math.cos(j * th) for j in (i - 1, i, i + 1))
                    put(a, nbrs[i], 4 * c_i)                 # tangent 1
                    put(a, opp[i], fs * (c_i + c_next))
                    put(b, nbrs[i], 4 * c_prev)              # tangent 2: tangent 1 rotated
                    put(b, opp[i], fs * (c_prev + c_i))
        else:   # crease: between the first and the last sharp edge
            ends = [i for i, s in enumerate(sharp) if s]
            c0, c1 = ends[0], ends[-1]
            put(p, v, 2.0 / 3.0)
            put(p, nbrs[c0], 1.0 / 6.0)
            put(p, nbrs[c1], 1.0 / 6.0)
            k = c1 - c0 - 1
            if scheme == "loop":
                put(a, nbrs[c0], 1.5), put(a, nbrs[c1], -1.5)
                if k == 0:
                    put(b, v, -6.0), put(b, nbrs[c0], 3.0), put(b, nbrs[c1], 3.0)
                elif k == 1:
                    put(b, v, -3.0), put(b, nbrs[c0 + 1], 3.0)
                elif k == 2:
                    r3 = math.sqrt(3.0)
                    put(b, v, -r3), put(b, nbrs[c0], -r3 / 2), put(b, nbrs[c1], -r3 / 2)
                    put(b, nbrs[c0 + 1], r3), put(b, nbrs[c0 + 2], r3)
                else:
                    th = math.pi / (k + 1)
                    put(b, nbrs[c0], -3 * math.sin(th)), put(b, nbrs[c1], -3 * math.sin(th))
                    for i in range(1, k + 1):
                        put(b, nbrs[c0 + i], -6 * (math.cos(th) - 1) * math.sin(i * th))
            else:
                put(a, nbrs[c0], 0.5), put(a, nbrs[c1], -0.5)
                if k == 0:
                    put(b, v, -6.0), put(b, nbrs[c0], 3.0), put(b, nbrs[c1], 3.0)
                elif k == 1:
                    put(b, v, -4 / 6), put(b, nbrs[c0], -1 / 6), put(b, nbrs[c1], -1 / 6)
                    put(b, nbrs[c0 + 1], 4 / 6), put(b, opp[c0], 1 / 6), put(b, opp[c0 + 1], 1 / 6)
                else:
                    kk = k + 1
                    th = math.pi / kk
                    den = 1.0 / (kk * (3.0 + math.cos(th)))
                    R = (math.cos(th) + 1.0) / math.sin(th)
                    put(b, v, 4 * R * (math.cos(th) - 1) * den)
                    put(b, nbrs[c0], -R * (1 + 2 * math.cos(th)) * den)
                    put(b, nbrs[c1], -R * (1 + 2 * math.cos(th)) * den)
                    put(b, opp[c0], math.sin(th) * den)
                    for i in range(1, kk):
                        put(b, nbrs[c0 + i], 4 * math.sin(i * th) * den)
                        put(b, opp[c0 + i], (math.sin(i * th) + math.sin((i + 1) * th)) * den)
        for d in (a, b):               # tangent masks sum to zero: the residue goes on v
            d[v] = d.get(v, 0.0) - sum(d.values())
        pos.append(p), t1.append(a), t2.append(b)
    return pos, t1, t2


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
