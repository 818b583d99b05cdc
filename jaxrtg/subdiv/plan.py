"""The subdivision plan: everything that depends on the faces and tags alone, computed once.

``plan(faces, level=L, scheme=...)`` builds, in NumPy (see ``docs/subdivision.md``):

1. the **initial steps** M0 -> M_k (:func:`~jaxrtg.subdiv.refine.refine`, composed into one
   stencil table over the control points): one step makes every face a triangle (loop) or a
   quad (catmark, bilinear) with at most one extraordinary old vertex; with Chaikin creasing
   the steps go on until every semi-sharp crease has decayed (at most the largest sharpness);
2. the **patches** of M_k: each face with the faces around its corners, in canonical order, and
   a configuration index (:mod:`~jaxrtg.subdiv.patches`);
3. the **basis function tables** of the configurations, by impulse response over the
   remaining ``L - k`` steps (:mod:`~jaxrtg.subdiv.tables`);
4. the **welding map**: every output vertex is evaluated exactly once (the coarse vertices first,
   as stencils over their stars from an owning patch's table row, then every group's owned
   points), so evaluation writes the welded output directly (:mod:`~jaxrtg.subdiv.weld`).

:func:`jaxrtg.subdiv.evaluate` applies the plan to vertex positions under ``jax.jit``.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.control import (NORMALS, Tags, check_options, check_topology, control_level,
                                   read_faces, read_tags)
from jaxrtg.subdiv.memory import check_memory
from jaxrtg.subdiv.patches import Patches, build_patches, check_valence
from jaxrtg.subdiv.refine import BETAS, CREASE_METHODS, INFINITE, SCHEMES, Rules, refine
from jaxrtg.subdiv.stencil import Stencil, readonly
from jaxrtg.subdiv.tables import dyadic_faces, dyadic_points, point_rows, tables
from jaxrtg.subdiv.weld import canonical_owned, check_owners, point_keys, side_owners, vertex_stage

MAX_LEVEL = 10


@dataclasses.dataclass(frozen=True, eq=False)
class Group:
    """Patches of one configuration that own the same table rows: one gather + one matmul.

    Attributes:
        config: index into ``Plan.tables``.
        patches: (n,) int32 coarse faces.
        rows: (P',) int32 owned table rows; output vertex ``offset + r * n + k`` is row
            ``rows[r]`` of patch ``k``.
        offset: first output vertex of the group.
    """

    config: int
    patches: np.ndarray
    rows: np.ndarray
    offset: int

    def __post_init__(self):
        object.__setattr__(self, "patches", readonly(self.patches, np.int32))
        object.__setattr__(self, "rows", readonly(self.rows, np.int32))
        if self.patches.ndim != 1 or self.rows.ndim != 1 or not len(self.patches) or not len(self.rows):
            raise AssertionError("empty group")

    @property
    def size(self) -> int:
        """Output vertices of the group."""
        return int(len(self.rows) * len(self.patches))


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """Host precompute of the subdivision of one face set at one level (frozen, self-checking).

    Attributes:
        level, scheme, boundary, crease_method, smooth_triangles, beta, limit, normals: the
            options (see :func:`plan`).
        num_input_vertices: V0, rows the vertex array passed to ``evaluate`` must have.
        num_vertices: N, welded output vertices.
        faces: (F_out, d) int32 output faces over the welded vertices, oriented like the input:
            triangles for loop, quads for catmark and bilinear; hole faces left out.
        initial_steps: k, the steps M0 -> M_k done before the tables.
        stencil: the initial steps as one :class:`Stencil` (V_k rows over V0 columns).
        coarse_faces: (F_k, d) int32 faces of M_k over the stencil's rows, in refinement order
            (see :mod:`jaxrtg.subdiv.refine`).
        coarse_hole: (F_k,) bool coarse faces that are not output (holes).
        coarse_edges: (E_k, 2) int32 edges of M_k (``v0 < v1``, sorted); coarse_side_edge:
            (F_k, d) int32 edge of side i (corner i -> i + 1) of every coarse face.
        patches: :class:`~jaxrtg.subdiv.patches.Patches` of M_k (config -1 for holes).
        tables: tuple of :class:`~jaxrtg.subdiv.tables.BasisTable`, one per configuration.
        vertices: (n_v,) int32 the coarse vertices evaluated first, output vertices 0..n_v-1.
        vertex_stencil: their output points as a :class:`Stencil` over the coarse vertices.
        vertex_tangents: the two limit tangent stencils of those points (``normals="limit"``),
            else None.
        groups: tuple of :class:`Group`, output vertices n_v.. in order.
        weld: (F_k, P) int32 output vertex of every dyadic point of every coarse face
            (:func:`~jaxrtg.subdiv.tables.dyadic_points` order in the patch's canonical corner
            order); -1 on holes.
        source_face: (N,) int32 an input face containing each output vertex.
        source_bary: (N, 3) float64 barycentrics there (loop only, multiples of 2**-L), else None.

    Example:
        >>> import jaxrtg
        >>> p = jaxrtg.subdiv.plan(jaxrtg.mesh.icosahedron().faces, level=2)
        >>> p.faces.shape, p.num_vertices, p.table_stats()["configurations"]
        ((320, 3), 162, 2)
    """

    level: int
    scheme: str
    boundary: str
    crease_method: str
    smooth_triangles: bool
    beta: str
    limit: bool
    normals: str
    num_input_vertices: int
    num_vertices: int
    faces: np.ndarray
    initial_steps: int
    stencil: Stencil
    coarse_faces: np.ndarray
    coarse_hole: np.ndarray
    coarse_edges: np.ndarray
    coarse_side_edge: np.ndarray
    patches: Patches
    tables: tuple
    vertices: np.ndarray
    vertex_stencil: Stencil
    vertex_tangents: tuple | None
    groups: tuple
    weld: np.ndarray
    source_face: np.ndarray
    source_bary: np.ndarray | None

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        for name, dt in (("faces", np.int32), ("coarse_faces", np.int32), ("coarse_hole", bool),
                         ("coarse_edges", np.int32), ("coarse_side_edge", np.int32),
                         ("vertices", np.int32), ("weld", np.int32), ("source_face", np.int32)):
            put(name, readonly(getattr(self, name), dt))
        if self.source_bary is not None:
            put("source_bary", readonly(self.source_bary, np.float64))
        put("tables", tuple(self.tables))
        put("groups", tuple(self.groups))
        d = 3 if self.scheme == "loop" else 4
        bad = []
        if self.scheme not in SCHEMES or self.beta not in BETAS or self.normals not in NORMALS \
                or self.crease_method not in CREASE_METHODS:
            bad.append("unknown option")
        if not 1 <= self.initial_steps <= self.level:
            bad.append("initial steps outside [1, level]")
        n = 2 ** (self.level - self.initial_steps)
        P = len(dyadic_points(n, d))
        Vk, N = self.stencil.num_rows, self.num_vertices
        if self.stencil.num_controls != self.num_input_vertices:
            bad.append("stencil columns != input vertices")
        if self.faces.ndim != 2 or self.faces.shape[1] != d or self.coarse_faces.shape[1] != d:
            bad.append("face size")
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= N):
            bad.append("output face index out of range")
        if self.coarse_faces.max() >= Vk or self.coarse_hole.shape != (len(self.coarse_faces),) \
                or self.coarse_side_edge.shape != self.coarse_faces.shape \
                or self.coarse_side_edge.max() >= len(self.coarse_edges):
            bad.append("coarse faces")
        if self.weld.shape != (len(self.coarse_faces), P) or self.weld.max() >= N:
            bad.append("weld")
        for t in self.tables:
            if t.segments != n or t.limit != self.limit \
                    or (t.tangent_u is None) != (self.normals != "limit"):
                bad.append("table level or options")
                break
        nv = len(self.vertices)
        if self.vertex_stencil.num_rows != nv or self.vertex_stencil.num_controls != Vk:
            bad.append("vertex stencil shape")
        if (self.vertex_tangents is None) != (self.normals != "limit"):
            bad.append("vertex tangents")
        offset = nv
        for g in self.groups:
            if g.offset != offset or not 0 <= g.config < len(self.tables) \
                    or g.rows.max() >= P or g.patches.max() >= len(self.coarse_faces):
                bad.append("groups")
                break
            offset += g.size
        if offset != N or self.source_face.shape != (N,):
            bad.append("output count")
        if (self.source_bary is None) != (self.scheme != "loop"):
            bad.append("source_bary")
        if bad:
            raise AssertionError(f"inconsistent subdivision plan: {', '.join(bad)}")

    @property
    def face_size(self) -> int:
        """3 (loop: triangles) or 4 (catmark, bilinear: quads)."""
        return int(self.coarse_faces.shape[1])

    @property
    def segments(self) -> int:
        """n = 2**(level - initial_steps): segments per side of every coarse face."""
        return 2 ** (self.level - self.initial_steps)

    @property
    def tessellation(self) -> tuple[np.ndarray, np.ndarray]:
        """(points (P, 2) int32 (i, j), faces (n^2, d) int32 rows into points): the uniform split
        of every coarse face at n = :attr:`segments` segments per side, in the patch's canonical
        corner order (:func:`~jaxrtg.subdiv.tables.dyadic_points`)."""
        return dyadic_points(self.segments, self.face_size), dyadic_faces(self.segments, self.face_size)

    @property
    def triangles(self) -> np.ndarray:
        """(T, 3) int32 the output faces as triangles (quads split along their 0-2 diagonal)."""
        if self.face_size == 3:
            return self.faces
        q = self.faces
        return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).reshape(2, -1, 3) \
            .transpose(1, 0, 2).reshape(-1, 3)

    def to_scipy(self, which: str = "positions"):
        """The whole plan as one (N, V0) scipy CSR matrix over the control points, float64:
        ``which="positions"`` (output positions), or ``"tangent_u"`` / ``"tangent_v"`` (limit
        tangents, ``normals="limit"`` plans). A host twin of the device evaluation, for tests
        and peers; assembled on every call (nothing is cached)."""
        import scipy.sparse as sp

        j = {"positions": 0, "tangent_u": 1, "tangent_v": 2}.get(which)
        if j is None or (j and self.normals != "limit"):
            raise InputError(f"which must be 'positions' (or a tangent of a normals='limit' plan), "
                             f"got {which!r}")
        vst = [self.vertex_stencil, *(self.vertex_tangents or ())][j]
        parts = [vst.to_scipy()]
        for g in self.groups:
            tab = self.tables[g.config]
            w = [tab.weights, tab.tangent_u, tab.tangent_v][j][g.rows]          # (P', S)
            S = w.shape[1]
            ctrl = self.patches.controls[g.patches, :S]                         # (n, S)
            P, n = len(g.rows), len(g.patches)
            r = np.repeat(np.arange(P * n), S)
            c = np.broadcast_to(ctrl[None], (P, n, S)).reshape(-1)
            v = np.broadcast_to(w[:, None, :], (P, n, S)).reshape(-1)
            parts.append(sp.csr_matrix((v, (r, c)), shape=(P * n, self.stencil.num_rows)))
        return (sp.vstack(parts).tocsr() @ self.stencil.to_scipy()).tocsr()

    def table_stats(self) -> dict:
        """Configurations, groups, table bytes (float32 as evaluated) and support sizes."""
        live = self.patches.config >= 0
        return {
            "configurations": len(self.tables),
            "groups": len(self.groups),
            "table_bytes": int(sum(t.nbytes for t in self.tables)),
            "max_support": int(self.patches.support[live].max()) if live.any() else 0,
            "points_per_patch": int(self.weld.shape[1]),
            "initial_steps": int(self.initial_steps),
        }


def _steps_needed(level, rules: Rules) -> bool:
    """Whether Chaikin's semi-sharp creases are still alive (they need global steps)."""
    if rules.crease_method != "chaikin":
        return False
    s = level.edge_sharpness
    return bool(np.any((s > 0) & (s < INFINITE)))


def _tagged(level) -> bool:
    interior = level.edge_faces == 2
    return bool(np.any(level.edge_sharpness[interior] > 0) or np.any(level.vertex_sharpness > 0))


def _source(level_faces_parent, loop: bool):
    """(parent face of every child face) for one refinement step."""
    face = np.repeat(np.arange(len(level_faces_parent) - 1), np.diff(level_faces_parent))
    return np.concatenate([face, np.arange(len(level_faces_parent) - 1)]) if loop else face


def _child_bary(bary: np.ndarray, parent_offsets: np.ndarray) -> np.ndarray:
    """Barycentric corners (F, 3, 3) of the children of triangles with corners ``bary``."""
    mids = (bary + np.roll(bary, -1, axis=1)) / 2
    corner = [np.stack([bary[:, i], mids[:, i], mids[:, (i - 1) % 3]], 1) for i in range(3)]
    corners = np.stack(corner, 1).reshape(-1, 3, 3)               # corner ids 3f + i
    return np.concatenate([corners, mids])


def _build(f, sizes, nv0, tags: Tags, level: int, opts: dict, cache_dir) -> Plan:
    rules = Rules(scheme=opts["scheme"], crease_method=opts["crease_method"],
                  smooth_triangles=opts["smooth_triangles"], beta=opts["beta"])
    loop = rules.scheme == "loop"
    lev = control_level(f, sizes, nv0, tags, boundary=opts["boundary"])
    S, k = None, 0
    src = np.arange(len(sizes))
    bary = np.broadcast_to(np.eye(3), (len(sizes), 3, 3)).copy() if loop else None
    parent_corners = 0
    while k < level and (k == 0 or _steps_needed(lev, rules)):
        parent_corners = len(lev.corners)
        parent = lev.offsets
        lev, st = refine(lev, rules)
        S = st.to_scipy() if S is None else (st.to_scipy() @ S).tocsr()
        src = src[_source(parent, loop)]
        if loop:
            bary = _child_bary(bary, parent)
        k += 1
    stencil = Stencil.from_scipy(S)
    Fk = lev.dense_faces()
    d = Fk.shape[1]
    Vk = lev.num_vertices
    hole = lev.hole
    natural = parent_corners if loop else len(Fk)
    tagged = _tagged(lev)
    check_valence(Fk, Vk)
    pt = build_patches(Fk, Vk, natural=natural,
                       edge_sharpness=lev.edge_sharpness if tagged else None,
                       side_edge=lev.side_edge, vertex_sharpness=lev.vertex_sharpness)
    used = np.unique(pt.config[~hole])
    remap = np.full(len(pt.keys), -1, np.int64)
    remap[used] = np.arange(len(used))
    config = remap[pt.config]
    pt = dataclasses.replace(pt, config=config.astype(np.int32), keys=[pt.keys[i] for i in used])
    steps = level - k
    tabs = tables(pt.keys, d=d, tagged=tagged, rules=rules, steps=steps, limit=opts["limit"],
                  tangents=opts["normals"] == "limit", cache_dir=cache_dir)
    n = 2 ** steps
    key = point_keys(Fk, lev.side_edge, lev.edges, pt.rotation, n, Vk)
    own = canonical_owned(side_owners(Fk, lev.side_edge, hole, natural=natural), pt.rotation, n, hole)
    corner_pts = np.array([[0, 0], [n, 0], [n, n], [0, n]] if d == 4 else [[0, 0], [n, 0], [0, n]])
    corner_rows = point_rows(corner_pts, n, d)
    check_owners(key, own, hole, corner_rows)
    verts, vst, vtan, v_owner, v_row = vertex_stage(Fk, hole, pt, tabs, corner_rows, Vk)
    weld_id = np.full(key.max() + 1, -1, np.int64)
    weld_id[verts] = np.arange(len(verts))
    src_t, src_p = [v_owner], [v_row]
    # Groups: (configuration, owned-point pattern).
    live = np.flatnonzero(~hole)
    mask_id = np.unique(np.packbits(own[live], axis=1), axis=0, return_inverse=True)[1].reshape(-1)
    gkey = config[live] * (mask_id.max() + 1) + mask_id
    groups, offset = [], len(verts)
    for g in np.unique(gkey):
        tris = live[gkey == g]
        rows = np.flatnonzero(own[tris[0]])
        if len(rows) == 0:          # every point is a corner (level == initial steps)
            continue
        ids = offset + np.arange(len(rows))[:, None] * len(tris) + np.arange(len(tris))[None, :]
        weld_id[key[tris][:, rows].T] = ids
        src_t.append(np.broadcast_to(tris[None, :], ids.shape).ravel())
        src_p.append(np.broadcast_to(rows[:, None], ids.shape).ravel())
        groups.append(Group(config=int(config[tris[0]]), patches=tris, rows=rows, offset=offset))
        offset += len(rows) * len(tris)
    weld = weld_id[key]
    weld[hole] = -1
    out_faces = weld[live][:, dyadic_faces(n, d)].reshape(-1, d)
    src_t, src_p = np.concatenate(src_t), np.concatenate(src_p)
    source_bary = None
    if loop:
        pts = dyadic_points(n, 3)
        kk = (pt.rotation.astype(np.int64)[:, None] + np.arange(3)[None, :]) % 3
        corners = np.take_along_axis(bary, kk[:, :, None], 1)[src_t]     # (N, 3, 3)
        u, v = pts[src_p, 0] / n, pts[src_p, 1] / n
        source_bary = (1 - u - v)[:, None] * corners[:, 0] + u[:, None] * corners[:, 1] \
            + v[:, None] * corners[:, 2]
    return Plan(level=int(level), scheme=rules.scheme, boundary=opts["boundary"],
                crease_method=rules.crease_method, smooth_triangles=rules.smooth_triangles,
                beta=rules.beta, limit=bool(opts["limit"]), normals=opts["normals"],
                num_input_vertices=int(nv0), num_vertices=int(offset), faces=out_faces,
                initial_steps=k, stencil=stencil, coarse_faces=Fk, coarse_hole=hole,
                coarse_edges=lev.edges, coarse_side_edge=lev.side_edge.reshape(Fk.shape), patches=pt,
                tables=tabs, vertices=verts, vertex_stencil=vst, vertex_tangents=vtan,
                groups=tuple(groups), weld=weld, source_face=src[src_t], source_bary=source_bary)


_TAG_BOUNDARY = {0: "none", 1: "edgecorner", 2: "edge"}


def tag_options(mesh) -> dict:
    """The scheme options a mesh's OpenSubdiv tags ask for: ``boundary`` (``t
    interpolateboundary``: 0 none, 1 edge and corner, 2 edge only), ``crease_method`` (``t
    creasemethod chaikin``) and ``smooth_triangles`` (``t smoothtriangles smooth``); only the
    tags present.

    Example:
        >>> import jaxrtg
        >>> m = jaxrtg.mesh.icosahedron()
        >>> tag_options(m)
        {}
    """
    out = {}
    for name, ints, _, strings in getattr(mesh, "tags", ()):
        if name == "interpolateboundary" and ints and ints[0] in _TAG_BOUNDARY:
            out["boundary"] = _TAG_BOUNDARY[ints[0]]
        elif name == "creasemethod" and strings:
            out["crease_method"] = "chaikin" if strings[0] == "chaikin" else "uniform"
        elif name == "smoothtriangles" and strings:
            out["smooth_triangles"] = strings[0] == "smooth"
    return out


def _mesh_holes(mesh) -> np.ndarray | None:
    holes = [i for name, ints, _, _ in getattr(mesh, "tags", ()) if name == "hole" for i in ints]
    return np.asarray(holes, np.int64) if holes else None


_PLANS: dict[tuple, Plan] = {}


def plan(faces, *, level: int, scheme: str = "loop", boundary: str | None = None,
         creases=None, corners=None, holes=None, crease_method: str | None = None,
         smooth_triangles: bool | None = None, beta: str | None = None, limit: bool = False,
         normals: str = "shading", num_vertices: int | None = None, cache_dir=None) -> Plan:
    """Host precompute of subdivision for a fixed face set and its tags (NumPy; frozen result).

    Args:
        faces: (F, k) int faces, counter-clockwise, manifold: triangles for ``"loop"``, any
            polygons for ``"catmark"`` and ``"bilinear"`` (rows padded with -1 after a face's
            last corner), or a :class:`jaxrtg.mesh.Mesh` (its faces, vertex count, crease and
            corner tags, ``hole`` tags, and the options of :func:`tag_options` unless given).
        level: L >= 1; a loop output has ``F * 4**L`` triangles, a catmark one
            ``(corners of F) * 4**(L-1)`` quads.
        scheme: ``"loop"``, ``"catmark"`` (Catmull-Clark) or ``"bilinear"``.
        boundary: ``"edge"`` (default: boundary curves are B-splines; OpenSubdiv's EDGE_ONLY),
            ``"edgecorner"`` (also pins vertices with one face; alias ``"corner"``) or ``"none"``
            (faces at unsharpened boundary vertices become holes).
        creases: ``(pairs (K, 2) int vertex indices, sharpness (K,) or a scalar)``; sharpness
            >= 10 is infinitely sharp, fractions blend, semi-sharp values decay by 1 per level.
        corners: ``(vertices (C,), sharpness (C,) or a scalar)``.
        holes: (H,) faces that shape the surface but are not output.
        crease_method: ``"uniform"`` (default) or ``"chaikin"`` (OpenSubdiv's creasing methods).
        smooth_triangles: catmark only: OpenSubdiv's smooth-triangle edge weights next to
            triangles (default False, plain Catmull-Clark).
        beta: loop only: ``"warren"`` (default; libigl) or ``"loop"`` (Loop's original;
            OpenSubdiv).
        limit: evaluate limit positions at the dyadic points instead of the level-L points.
        normals: ``"shading"`` (the table weights applied to coarse vertex normals, normalized),
            ``"limit"`` (exact limit normals from tangent tables) or ``"none"`` (positions only;
            ``evaluate`` returns ``normals=None``).
        num_vertices: V0 when the vertex array has unused trailing rows (default max index + 1).
        cache_dir: folder for the on-disk basis function table cache (default: memory only).

    Returns:
        :class:`Plan`; plans of identical inputs are shared (a bounded in-memory cache).

    Raises:
        InputError: unknown options, level < 1 or above 10, faces that are not integers or
            beyond the int32 range, faces with fewer than 3 corners or a repeated vertex,
            non-triangles for loop, non-manifold edges or vertices, inconsistent orientation,
            tags naming missing elements or with negative sharpness, or a level whose plan
            would not fit in the memory budget (the message gives the estimate).

    Example:
        >>> import jaxrtg
        >>> m = jaxrtg.mesh.tetrahedron()
        >>> p = jaxrtg.subdiv.plan(m.faces, level=3)
        >>> out = jaxrtg.subdiv.evaluate(p, m.vertices)
        >>> out.positions.shape == (p.num_vertices, 3), p.faces.shape
        (True, (256, 3))
    """
    face_sizes = None
    if hasattr(faces, "faces") and hasattr(faces, "vertices"):  # a Mesh
        mesh = faces
        num_vertices = mesh.num_vertices if num_vertices is None else num_vertices
        faces, face_sizes = mesh.faces, mesh.face_sizes
        if creases is None and len(mesh.creases):
            creases = (mesh.creases, mesh.crease_sharpness)
        if corners is None and len(mesh.corners):
            corners = (mesh.corners, mesh.corner_sharpness)
        holes = _mesh_holes(mesh) if holes is None else holes
        tagged = tag_options(mesh)
        boundary = tagged.get("boundary", "edge") if boundary is None else boundary
        crease_method = tagged.get("crease_method", "uniform") if crease_method is None else crease_method
        smooth_triangles = tagged.get("smooth_triangles", False) if smooth_triangles is None \
            else smooth_triangles
    boundary = "edge" if boundary is None else boundary
    crease_method = "uniform" if crease_method is None else crease_method
    beta = ("warren" if scheme == "loop" else "loop") if beta is None else beta
    boundary = check_options(level=level, scheme=scheme, beta=beta, boundary=boundary,
                             crease_method=crease_method, normals=normals)
    if level > MAX_LEVEL:
        raise InputError(f"level {level} is above the supported maximum {MAX_LEVEL}")
    if smooth_triangles and scheme != "catmark":
        raise InputError("smooth_triangles applies to scheme 'catmark' only")
    f, sizes = read_faces(faces, face_sizes)
    nv = int(f.max()) + 1 if num_vertices is None else int(num_vertices)
    if nv <= int(f.max()):
        raise InputError(f"faces index vertex {int(f.max())} but num_vertices is {nv}")
    tags = read_tags(nv, len(f), creases=creases, corners=corners, holes=holes)
    check_topology(f, sizes, nv, scheme)
    check_memory(f, sizes, nv, scheme=scheme, level=int(level), normals=normals)
    opts = dict(scheme=scheme, boundary=boundary, crease_method=crease_method,
                smooth_triangles=bool(smooth_triangles), beta=beta, limit=bool(limit),
                normals=normals)
    ident = (hashlib.sha1(f.tobytes() + sizes.tobytes() + tags.key()).hexdigest(), f.shape, nv,
             int(level), tuple(sorted(opts.items())))
    hit = _PLANS.get(ident)
    if hit is None:
        hit = _build(f, sizes, nv, tags, int(level), opts, cache_dir)
        if len(_PLANS) >= 16:
            _PLANS.pop(next(iter(_PLANS)))
        _PLANS[ident] = hit
    return hit
