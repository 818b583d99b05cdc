"""The subdivision plan: everything that depends on the faces alone, computed once on the host.

``plan(faces, level=L)`` builds, in NumPy:

1. the **initial step** M0 -> M1 as a stencil table (CSR sizes/offsets/indices/weights);
2. the **M1 normal table**: incident M1 faces of every M1 vertex, and a boundary flag;
3. the **patches** of M1: per M1 triangle its control points (triangle + one-ring of faces) in
   canonical order, the extraordinary vertex rotated to local 0, and a configuration index;
4. the **tessellation** of every M1 triangle at ``2**(L-1)`` segments per edge;
5. the **basis function tables**, one per configuration (:mod:`jaxrtg.subdiv.tables`);
6. the **welding map**: every output vertex is evaluated exactly once (the M1 vertices first, as
   one-ring stencils from their owning patch's table row, then every group's owned points), so
   evaluation writes the welded output directly (:mod:`jaxrtg.subdiv.weld`).

:func:`jaxrtg.subdiv.evaluate` then applies the plan to vertex positions under ``jax.jit``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.topology import edges as mesh_edges
from jaxrtg.mesh.topology import one_rings, vertex_faces
from jaxrtg.subdiv.patches import Patches, build_patches
from jaxrtg.subdiv.rules import BETAS, BOUNDARIES, loop_step
from jaxrtg.subdiv.stencil import Stencil, readonly
from jaxrtg.subdiv.tables import BasisTable, dyadic_points, dyadic_triangles, table
from jaxrtg.subdiv.weld import point_keys, source_barycentrics, vertex_stage

SCHEMES = ("loop",)
NORMALS = ("shading", "limit")
MAX_LEVEL = 10  # beyond this even a single triangle's output is over 4 million triangles


@dataclasses.dataclass(frozen=True, eq=False)
class NormalTable:
    """Incident M1 faces of every M1 vertex (CSR) and a boundary flag.

    Attributes:
        offsets: (V1 + 1,) int64; faces: (sum,) int32 M1 face ids; boundary: (V1,) bool.
    """

    offsets: np.ndarray
    faces: np.ndarray
    boundary: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Group:
    """Patches of one configuration that own the same table rows: one gather + one matmul.

    Attributes:
        config: index into ``Plan.tables``.
        patches: (n,) int32 M1 triangle ids.
        gather: (S, n) int32 control points in the plan's internal M1 order (see ``Plan.m1_order``).
        rows: (P',) int32 owned table rows (points); output vertex ``offset + r * n + k`` is row
            ``rows[r]`` of patch ``k``.
        weights: (P', S) float64 table rows; tangent_u, tangent_v: same for the tangent tables
            (``normals="limit"``) or None.
        offset: first output vertex of the group.
    """

    config: int
    patches: np.ndarray
    gather: np.ndarray
    rows: np.ndarray
    weights: np.ndarray
    tangent_u: np.ndarray | None
    tangent_v: np.ndarray | None
    offset: int


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """Host precompute of Loop subdivision of one face set at one level (frozen, hashable by id).

    Attributes:
        faces: (F0 * 4**L, 3) int32 output triangles over the welded vertices, oriented like the
            input.
        num_vertices: N, welded output vertices.
        num_input_vertices: V0, rows the vertex array passed to ``evaluate`` must have.
        level, scheme, beta, boundary, limit, normals: the options.
        input_faces: (F0, 3) int32.
        stencil: the initial step M0 -> M1 (:class:`Stencil`, V1 rows over V0 columns): M1 vertex
            ``v < V0`` is the vertex point of input vertex ``v``, ``V0 + e`` the point on edge
            ``m0_edges[e]``.
        m0_edges: (E0, 2) int32 input edges.
        m1_faces: (4 F0, 3) int32 faces of M1 over the stencil's rows: block ``k < 3`` holds the
            corner triangles at corner ``k`` of every input face, block 3 the centre triangles;
            M1 face ``t`` lies in input face ``t % F0``.
        m1_normals: :class:`NormalTable`.
        patches: :class:`~jaxrtg.subdiv.patches.Patches` of M1.
        tables: tuple of :class:`~jaxrtg.subdiv.tables.BasisTable`, one per configuration.
        groups: tuple of :class:`Group` in output order.
        weld: (4 F0, P) int32 output vertex of every tessellation point (P = (n+1)(n+2)/2,
            ``tables[0].points`` order, canonical corner order of the patch) of every M1 triangle.
        source_face: (N,) int32 an input face containing each output vertex.
        source_bary: (N, 3) float64 its barycentric coordinates there (multiples of 2**-L):
            a substitute surface evaluated at (source_face, source_bary) has this plan's output
            layout.
        m1_order: (V1,) int32 M1 vertex of each internal row (rows grouped by stencil tap count).
        vertex_taps: the M1 vertices' output points (output vertices ``0..`` up to the first
            group's ``offset``): per tap count K, (idx (K, n) internal M1 rows, weights (k, K, n)),
            k = 1, or 3 with the tangent rows for ``normals="limit"``.

    Example:
        >>> import jaxrtg
        >>> p = jaxrtg.subdiv.plan(jaxrtg.mesh.icosahedron().faces, level=2)
        >>> p.faces.shape, p.num_vertices, p.table_stats()["configurations"]
        ((320, 3), 162, 2)
    """

    faces: np.ndarray
    num_vertices: int
    num_input_vertices: int
    level: int
    scheme: str
    beta: str
    boundary: str
    limit: bool
    normals: str
    input_faces: np.ndarray
    stencil: Stencil
    m0_edges: np.ndarray
    m1_faces: np.ndarray
    m1_normals: NormalTable
    patches: Patches
    tables: tuple
    groups: tuple
    weld: np.ndarray
    source_face: np.ndarray
    source_bary: np.ndarray
    m1_order: np.ndarray
    taps: tuple = ()          # stage 1: ((idx (K, n), w (K, n)), ...) over M0, internal order
    normal_taps: tuple = ()   # stage 2: (idx (K, n) into M1 faces, F1 = zero pad), internal order
    m1_faces_internal: np.ndarray | None = None
    vertex_taps: tuple = ()   # M1 vertices' output points: ((idx (K, n), w (k, K, n)), ...)

    @property
    def tessellation(self) -> tuple[np.ndarray, np.ndarray]:
        """(points (P, 2) int32 (i, j), triangles (4**(L-1), 3) int32 rows into points): the
        uniform split of every M1 triangle at n = 2**(L-1) segments per edge; point (i, j) is
        c0 + i/n (c1 - c0) + j/n (c2 - c0) in the patch's canonical corner order."""
        n = 2 ** (self.level - 1)
        return dyadic_points(n), dyadic_triangles(n)

    def table_stats(self) -> dict:
        """Configurations, groups, table bytes (float32 as evaluated) and support sizes."""
        return {
            "configurations": len(self.tables),
            "groups": len(self.groups),
            "table_bytes": int(sum(t.nbytes for t in self.tables)),
            "group_table_bytes": int(sum(g.weights.size * 4 * (1 if g.tangent_u is None else 3)
                                         for g in self.groups)),
            "max_support": int(self.patches.support.max()),
            "points_per_patch": int(self.weld.shape[1]),
        }


def output_size(num_faces: int, num_edges: int, num_vertices: int, level: int) -> tuple[int, int]:
    """(output vertices, output faces) of ``level`` Loop steps (closed-form, nothing allocated)."""
    s = 2 ** level
    return (num_vertices + num_edges * (s - 1) + num_faces * (s - 1) * (s - 2) // 2,
            num_faces * 4 ** level)


def _memory_budget() -> int:
    env = os.environ.get("JAXRTG_MEMORY_BUDGET")
    if env:
        return int(float(env))
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def check_faces(faces, *, level, scheme, beta, boundary, normals, num_vertices=None):
    """Eager checks of the plan's inputs; returns (faces (F, 3) int32, V0)."""
    if scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if beta not in BETAS:
        raise InputError(f"beta must be one of {BETAS}, got {beta!r}")
    if boundary not in BOUNDARIES:
        raise InputError(f"boundary must be one of {BOUNDARIES}, got {boundary!r}")
    if normals not in NORMALS:
        raise InputError(f"normals must be one of {NORMALS}, got {normals!r}")
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)):
        raise InputError(f"level must be an integer >= 1, got {level!r}")
    if level < 1:
        raise InputError(f"level must be >= 1, got {level}")
    if level > MAX_LEVEL:
        raise InputError(f"level {level} is above the supported maximum {MAX_LEVEL}")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"scheme 'loop' needs triangles: faces must be (F, 3), got shape {f.shape} "
                         "(quads and polygons are not Loop control meshes)")
    if len(f) == 0:
        raise InputError("faces is empty")
    if f.dtype.kind not in "iu":
        raise InputError(f"faces must be integers, got dtype {f.dtype}")
    if np.any(f < 0):
        bad = int(np.argwhere(f < 0)[0, 0])
        raise InputError(f"scheme 'loop' needs triangles: face {bad} has a negative index "
                         f"{f[bad].tolist()} (padded polygon?)")
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    if np.any(rep):
        bad = int(np.flatnonzero(rep)[0])
        raise InputError(f"face {bad} repeats a vertex: {f[bad].tolist()}")
    f = f.astype(np.int32)
    nv = int(f.max()) + 1 if num_vertices is None else int(num_vertices)
    if nv <= int(f.max()):
        raise InputError(f"faces index vertex {int(f.max())} but num_vertices is {nv}")
    e = mesh_edges(f)
    if np.any(e.nonmanifold):
        k = int(np.flatnonzero(e.nonmanifold)[0])
        a, b = e.vertices[k].tolist()
        raise InputError(f"edge ({a}, {b}) is non-manifold: shared by {int(e.count[k])} faces")
    one_rings(f, num_vertices=nv)  # raises on inconsistent orientation / non-manifold vertices
    n_out, f_out = output_size(len(f), e.num_edges, nv, int(level))
    n = 2 ** (int(level) - 1)
    est = f_out * 12 + n_out * (4 + 24 + 24 + 24) + 4 * len(f) * (n + 1) * (n + 2) // 2 * 4 * 3
    if est > _memory_budget():
        raise InputError(
            f"level {level} output would need about {est / 2**30:.1f} GiB ({n_out:,} vertices, "
            f"{f_out:,} faces), more than the memory budget of {_memory_budget() / 2**30:.1f} GiB")
    return f, nv


def _build(f, nv0, level, beta, boundary, limit, normals, cache_dir) -> Plan:
    nf0 = len(f)
    n = 2 ** (level - 1)
    step = loop_step(f, nv0, beta=beta, boundary=boundary)
    F1 = step.faces.astype(np.int64)
    V1 = step.stencil.num_rows
    patches = build_patches(F1, V1, nf0)
    tangents = normals == "limit"
    tables = tuple(table(k, level=level, beta=beta, boundary=boundary, limit=limit,
                         tangents=tangents, cache_dir=cache_dir) for k in patches.keys)
    pts = dyadic_points(n)

    # Global key and owner of every tessellation point of every M1 triangle.
    e1 = mesh_edges(F1.astype(np.int32))
    k3 = (patches.rotation.astype(np.int64)[:, None] + np.arange(3)[None, :]) % 3
    key, own = point_keys(F1, e1, k3, nf0, n)
    T = len(F1)

    # Internal M1 order: stencil rows grouped by tap count (the fused initial step).
    taps, order = [], []
    for rows, idx, w in step.stencil.tap_groups():
        taps.append((readonly(idx, np.int32), readonly(w, np.float64)))
        order.append(rows)
    m1_order = np.concatenate(order)
    internal = np.empty(V1, np.int64)
    internal[m1_order] = np.arange(V1)

    # M1 vertices (the tessellation corners) are evaluated apart, as a short stencil over their
    # one-ring taken from the owning patch's table row: no triangle then owns a corner, which
    # leaves one owned-row pattern per configuration (plus boundary variants), i.e. few groups.
    weld_id = np.full(key.max() + 1, -1, np.int64)
    corner_rows = tables[0].rows([(0, 0), (n, 0), (0, n)])
    vertex_taps, src_t_parts, src_p_parts, offset = vertex_stage(
        key, own, corner_rows, patches, tables, internal, V1, weld_id, e1)
    own[:, corner_rows] = False

    # Groups: (configuration, owned-row mask).
    mask_id = np.unique(np.packbits(own, axis=1), axis=0, return_inverse=True)[1].reshape(-1)
    gkey = patches.config.astype(np.int64) * (mask_id.max() + 1) + mask_id
    glist = []
    for g in np.unique(gkey):
        tris = np.flatnonzero(gkey == g)
        cfg = int(patches.config[tris[0]])
        rows = np.flatnonzero(own[tris[0]])
        if len(rows) == 0:  # e.g. level 1: every point is a corner
            continue
        tab = tables[cfg]
        S = tab.weights.shape[1]
        gather = internal[patches.controls[tris, :S]].T
        out_ids = offset + np.arange(len(rows))[:, None] * len(tris) + np.arange(len(tris))[None, :]
        weld_id[key[tris][:, rows].T] = out_ids
        src_t_parts.append(np.broadcast_to(tris[None, :], out_ids.shape).ravel())
        src_p_parts.append(np.broadcast_to(rows[:, None], out_ids.shape).ravel())
        glist.append(Group(
            config=cfg, patches=readonly(tris, np.int32), gather=readonly(gather, np.int32),
            rows=readonly(rows, np.int32), weights=readonly(tab.weights[rows]),
            tangent_u=None if tab.tangent_u is None else readonly(tab.tangent_u[rows]),
            tangent_v=None if tab.tangent_v is None else readonly(tab.tangent_v[rows]),
            offset=offset))
        offset += len(rows) * len(tris)
    N = offset
    weld = weld_id[key]
    tri_local = dyadic_triangles(n)
    out_faces = weld[:, tri_local].reshape(-1, 3)

    src_t = np.concatenate(src_t_parts)
    bary = source_barycentrics(src_t, np.concatenate(src_p_parts), k3, nf0, pts)

    # M1 normal table, and its padded per-tap-group layout for evaluation.
    vf_off, vf = vertex_faces(F1.astype(np.int32), num_vertices=V1)
    bnd1 = np.zeros(V1, bool)
    bnd1[e1.vertices[e1.boundary].ravel()] = True
    counts = np.diff(vf_off)
    normal_taps = []
    start = 0
    for idx, _ in taps:
        rows = m1_order[start:start + idx.shape[1]]
        start += idx.shape[1]
        K = max(int(counts[rows].max()), 1)  # unused input vertices have no faces
        slot = vf_off[rows][None, :] + np.arange(K)[:, None]
        valid = np.arange(K)[:, None] < counts[rows][None, :]
        normal_taps.append(readonly(np.where(valid, vf[np.minimum(slot, len(vf) - 1)], T), np.int32))

    return Plan(
        faces=readonly(out_faces, np.int32), num_vertices=int(N), num_input_vertices=int(nv0),
        level=int(level), scheme="loop", beta=beta, boundary=boundary, limit=bool(limit),
        normals=normals, input_faces=readonly(f, np.int32), stencil=step.stencil,
        m0_edges=step.edges, m1_faces=readonly(F1, np.int32),
        m1_normals=NormalTable(readonly(vf_off, np.int64), readonly(vf, np.int32), readonly(bnd1)),
        patches=patches, tables=tables, groups=tuple(glist), weld=readonly(weld, np.int32),
        source_face=readonly(src_t % nf0, np.int32), source_bary=readonly(bary, np.float64),
        m1_order=readonly(m1_order, np.int32), taps=tuple(taps), normal_taps=tuple(normal_taps),
        m1_faces_internal=readonly(internal[F1], np.int32), vertex_taps=vertex_taps)


_PLANS: dict[tuple, Plan] = {}


def plan(faces, *, level: int, scheme: str = "loop", beta: str = "warren", boundary: str = "edge",
         limit: bool = False, normals: str = "shading", num_vertices: int | None = None,
         cache_dir=None) -> Plan:
    """Host precompute of Loop subdivision for a fixed face set (NumPy; frozen result).

    Args:
        faces: (F, 3) int triangles, consistently oriented, manifold (or a ``jaxrtg.mesh.Mesh``).
        level: L >= 1; the output has ``F * 4**L`` triangles.
        scheme: ``"loop"``.
        beta: ``"warren"`` (libigl) or ``"loop"`` (Loop's original, OpenSubdiv).
        boundary: ``"edge"`` (boundary curves are cubic B-splines; libigl, OpenSubdiv EDGE_ONLY)
            or ``"corner"`` (boundary vertices of a single face are pinned).
        limit: evaluate limit positions at the dyadic points instead of the level-L points.
        normals: ``"shading"`` (the table weights applied to M1 vertex normals, normalized) or
            ``"limit"`` (exact limit normals from tangent tables).
        num_vertices: V0 when the vertex array has unused trailing rows (default max index + 1).
        cache_dir: folder for the on-disk basis function table cache (default: memory only).

    Returns:
        :class:`Plan`; plans of identical inputs are shared (cached in memory).

    Raises:
        InputError: quads/polygons, negative or repeated indices, non-manifold edges or
            vertices, inconsistent orientation, an unknown option, level < 1, or a level whose
            output would not fit in memory (the message gives the estimated size).

    Example:
        >>> import jaxrtg
        >>> m = jaxrtg.mesh.tetrahedron()
        >>> p = jaxrtg.subdiv.plan(m.faces, level=3)
        >>> out = jaxrtg.subdiv.evaluate(p, m.vertices)
        >>> out.positions.shape == (p.num_vertices, 3), p.faces.shape
        (True, (256, 3))
    """
    if hasattr(faces, "faces") and hasattr(faces, "vertices"):  # a Mesh
        num_vertices = len(faces.vertices) if num_vertices is None else num_vertices
        faces = faces.faces
    f, nv = check_faces(faces, level=level, scheme=scheme, beta=beta, boundary=boundary,
                        normals=normals, num_vertices=num_vertices)
    ident = (hashlib.sha1(f.tobytes()).hexdigest(), f.shape, nv, int(level), beta, boundary,
             bool(limit), normals)
    hit = _PLANS.get(ident)
    if hit is None:
        hit = _build(f, nv, int(level), beta, boundary, bool(limit), normals, cache_dir)
        if len(_PLANS) >= 16:
            _PLANS.pop(next(iter(_PLANS)))
        _PLANS[ident] = hit
    return hit
