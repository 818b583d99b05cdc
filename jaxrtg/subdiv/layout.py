"""The subdivision plan's data: :class:`Plan` (everything ``evaluate`` reads, frozen and
self-checking) and its :class:`Group` of patches (one gather + one matmul each).

:func:`jaxrtg.subdiv.plan` builds it (:mod:`~jaxrtg.subdiv.assemble`); :func:`jaxrtg.subdiv.evaluate`
applies it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.control import NORMALS
from jaxrtg.subdiv.patches import Patches
from jaxrtg.subdiv.refine import BETAS, CREASE_METHODS, SCHEMES
from jaxrtg.subdiv.stencil import Stencil, readonly
from jaxrtg.subdiv.tables import dyadic_faces, dyadic_points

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
