"""The reference twin's rules: one uniform refinement step of a mesh held in Python lists, from
OpenSubdiv's masks (``Sdc``), and the limit masks; used by :mod:`reference.subdiv`.

Every new vertex is a dictionary of weights over the parent's vertices, computed by a
per-element loop (see the rules listed in :mod:`reference.subdiv`). Nothing here imports
``jaxrtg.subdiv``.
"""

from __future__ import annotations

import math

import numpy as np

INF = np.float32(10.0)
SMOOTH, DART, CREASE, CORNER = "smooth", "dart", "crease", "corner"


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
