"""The thesis's baselines: linear, PN-triangle, Phong and QAS tessellation, in the BFT output layout.

``substitute(vertices, faces, method=..., level=L)`` tessellates every input triangle at ``2**L``
segments per edge (the point set of ``L`` Loop steps) and evaluates one substitute surface there.
Its output has the same welded vertex order and faces as ``jaxrtg.subdiv.plan(faces, level=L)``,
so a substitute and the true subdivision surface compare vertex by vertex.

How it runs (one jit function per plan, no Python loop over faces or vertices):

1. per input triangle, Bézier control points from its corners and vertex normals (QAS: from the
   limit positions and limit normals of the six vertices one Loop step puts on it);
2. one dense matmul ``basis (P × K) @ control points (K × F·T·3)``, P = points per triangle,
   T frames minor (a single frame is T = 1);
3. one gather of the welded vertices out of the (P·F, 3·T) grid (``plan.source_face``,
   ``plan.source_bary`` tell which triangle and which point each welded vertex is).

Vertex normals of the input mesh (linear, Phong, PN) are **area-weighted**: the sum of the
incident faces' unnormalized cross products, normalized.

Example:
    >>> import numpy as np, jaxrtg
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> out = jaxrtg.subdiv.substitute(V, F, method="pn", level=2)
    >>> out.positions.shape == (jaxrtg.subdiv.plan(F, level=2).num_vertices, 3)
    True
"""

from __future__ import annotations

import dataclasses
import hashlib
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv import substitute_patches as sp
from jaxrtg.subdiv.evaluate import Subdivided, check_vertex_frames, evaluate
from jaxrtg.subdiv.plan import plan as bft_plan

__all__ = ["METHODS", "SubstitutePlan", "substitute", "substitute_plan", "vertex_normals"]

METHODS = ("linear", "phong", "pn", "qas")
# Bézier degrees of (positions, normals) per method.
_DEGREES = {"linear": (1, 1), "phong": (2, 1), "pn": (3, 2), "qas": (2, 2)}


@dataclasses.dataclass(frozen=True, eq=False)
class SubstitutePlan:
    """Host precompute of one substitute at one level (frozen; NumPy arrays are read-only).

    Attributes:
        method: one of :data:`METHODS`. level: subdivision level L (>= 1). alpha: Phong's α.
        source_faces: (F, 3) int32 input triangles.
        faces: (F·4**L, 3) int32 output triangles, identical to ``plan(faces, level=L).faces``.
        num_vertices: N, welded output vertices (== the BFT plan's).
        slot: (N,) int32, welded vertex -> row ``p·F + f`` of the per-triangle grid (point p of
            triangle f).
        basis, normal_basis: (P, K) float64 Bernstein tables at the P points of one triangle.
        qas_nodes: (F, 6) int32 for QAS: the level-1 vertices on each input triangle (corners,
            then edge vertices of (0,1), (1,2), (2,0)); ``None`` otherwise.
        limit_plan: for QAS, the level-1 BFT plan with ``limit=True, normals="limit"``.
    """

    method: str
    level: int
    alpha: float
    source_faces: np.ndarray
    num_source_vertices: int
    faces: np.ndarray
    num_vertices: int
    slot: np.ndarray
    basis: np.ndarray
    normal_basis: np.ndarray
    qas_nodes: np.ndarray | None = None
    limit_plan: object = None

    def __post_init__(self):
        for name in ("source_faces", "faces", "slot", "basis", "normal_basis", "qas_nodes"):
            arr = getattr(self, name)
            if arr is not None:
                arr.setflags(write=False)
        P = self.basis.shape[0]
        F = self.source_faces.shape[0]
        assert np.allclose(self.basis.sum(1), 1.0) and np.allclose(self.normal_basis.sum(1), 1.0)
        assert self.slot.shape == (self.num_vertices,) and self.slot.min() >= 0 and self.slot.max() < P * F


def _check_method(method, level, alpha) -> None:
    if method not in METHODS:
        raise InputError(f"substitute method must be one of {METHODS}, got {method!r}")
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level < 1:
        raise InputError(f"substitute level must be an integer >= 1, got {level!r}")
    if not np.isfinite(alpha):
        raise InputError(f"Phong alpha must be finite, got {alpha!r}")


def _check_faces(faces) -> np.ndarray:
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"substitutes need triangles: faces must have shape (F, 3), got {f.shape}"
                         + (" (quads: use a triangulated mesh)" if f.ndim == 2 and f.shape[1] == 4 else ""))
    if f.shape[0] == 0:
        raise InputError("faces is empty")
    if not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"faces must be integer indices, got dtype {f.dtype}")
    if f.min() < 0:
        raise InputError(f"faces holds a negative index at face {int(np.argwhere(f < 0)[0, 0])}")
    if f.max() > np.iinfo(np.int32).max:
        fi, ci = (int(x) for x in np.argwhere(f > np.iinfo(np.int32).max)[0])
        raise InputError(f"face {fi} corner {ci} has index {int(f[fi, ci])}, beyond the int32 range")
    return np.ascontiguousarray(f, dtype=np.int32)


def _slots(source_face, source_bary, num_faces: int, level: int) -> np.ndarray:
    """Welded vertex -> row p·F + f of the per-triangle grid at 2**level segments."""
    s = 2 ** level
    scaled = np.asarray(source_bary, np.float64) * s
    ijk = np.rint(scaled).astype(np.int64)
    bad = np.abs(scaled - ijk).max(axis=1) > 1e-6
    if bad.any() or not np.all(ijk.sum(1) == s):
        raise AssertionError(f"plan.source_bary is not on the 2**{level} grid at vertex {int(np.argmax(bad))}")
    a = s - ijk[:, 0]
    point = a * (a + 1) // 2 + (a - ijk[:, 1])
    return (point * num_faces + np.asarray(source_face, np.int64)).astype(np.int32)


def _qas_nodes(faces: np.ndarray, plan1) -> np.ndarray:
    """(F, 6) level-1 vertex ids on each input triangle: 3 corners, then edges 01, 12, 20."""
    V0 = int(faces.max()) + 1
    f = np.asarray(plan1.source_face, np.int64)
    ijk = np.rint(np.asarray(plan1.source_bary, np.float64) * 2).astype(np.int64)
    tri = faces[f].astype(np.int64)                                   # (N1, 3)
    ids = np.arange(len(f), dtype=np.int64)
    corner = ijk.max(1) == 2
    corner_of = np.full(V0, -1, np.int64)
    corner_of[tri[corner, np.argmax(ijk[corner], 1)]] = ids[corner]
    # an edge vertex has two 1s: its edge is the two corners with weight 1
    ev = ~corner
    pair = np.sort(np.where(ijk[ev] == 1, tri[ev], V0)[:, :], axis=1)[:, :2]
    keys = pair[:, 0] * V0 + pair[:, 1]
    order = np.argsort(keys)
    keys, edge_ids = keys[order], ids[ev][order]

    def edge(a, b):
        k = np.minimum(a, b) * V0 + np.maximum(a, b)
        pos = np.searchsorted(keys, k)
        if np.any(pos >= len(keys)) or np.any(keys[np.minimum(pos, len(keys) - 1)] != k):
            raise AssertionError("level-1 plan lacks an edge vertex of the input mesh")
        return edge_ids[pos]

    F64 = faces.astype(np.int64)
    nodes = np.stack([corner_of[F64[:, 0]], corner_of[F64[:, 1]], corner_of[F64[:, 2]],
                      edge(F64[:, 0], F64[:, 1]), edge(F64[:, 1], F64[:, 2]), edge(F64[:, 2], F64[:, 0])], 1)
    if nodes.min() < 0:
        raise AssertionError("level-1 plan lacks a corner vertex of the input mesh")
    return nodes.astype(np.int32)


@lru_cache(maxsize=64)
def _cached_plan(key, faces_bytes, shape, method, level, alpha) -> SubstitutePlan:
    faces = np.frombuffer(faces_bytes, np.int32).reshape(shape).copy()
    bft = bft_plan(faces, level=level)
    deg, ndeg = _DEGREES[method]
    pts = sp.triangle_points(2 ** level)
    qas_nodes = limit_plan = None
    if method == "qas":
        limit_plan = bft_plan(faces, level=1, limit=True, normals="limit")
        qas_nodes = _qas_nodes(faces, limit_plan)
    return SubstitutePlan(
        method=method, level=int(level), alpha=float(alpha), source_faces=faces,
        num_source_vertices=int(faces.max()) + 1, faces=np.asarray(bft.faces, np.int32),
        num_vertices=int(bft.num_vertices),
        slot=_slots(bft.source_face, bft.source_bary, faces.shape[0], level),
        basis=sp.bernstein_basis(deg, pts), normal_basis=sp.bernstein_basis(ndeg, pts),
        qas_nodes=qas_nodes, limit_plan=limit_plan)


def substitute_plan(faces, *, method: str, level: int, alpha: float = 0.75) -> SubstitutePlan:
    """Host precompute of a substitute (cached in memory by the faces' content).

    Args:
        faces: (F, 3) int triangles of the control mesh.
        method: ``"linear"``, ``"phong"``, ``"pn"`` or ``"qas"``.
        level: L >= 1; the output is the BFT plan's vertex set at level L.
        alpha: Phong tessellation's shape factor (ignored by the other methods).

    Raises:
        InputError: unknown method, level < 1, faces that are not triangles.
    """
    _check_method(method, level, alpha)
    f = _check_faces(faces)
    b = f.tobytes()
    return _cached_plan(hashlib.sha1(b).hexdigest(), b, f.shape, method, int(level), float(alpha))


def vertex_normals(vertices, faces):
    """(..., V, 3) area-weighted unit vertex normals: Σ of incident faces' cross products, normalized.

    Args:
        vertices: (..., V, 3) float (leading frame axes allowed). faces: (F, 3) int (NumPy, static).
    """
    v = jnp.asarray(vertices)
    faces = np.asarray(faces)
    tri = v[..., faces, :]                                                   # (..., F, 3, 3)
    cross = jnp.cross(tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :])
    acc = jnp.zeros_like(v).at[..., faces.reshape(-1), :].add(jnp.repeat(cross, 3, axis=-2))
    return sp.unit(acc)


def _grid(basis, ctrl, slot):
    """(T, N, 3): basis (P, K) @ ctrl (T, F, K, 3) as one GEMM, then rows ``slot`` of the grid.

    Frames are minor, (K, F·T·3), so the GEMM and the final gather move all T frames at once
    (a vmap over frames would gather T times from a frames-major grid).
    """
    T, F, K, _ = ctrl.shape
    c = jnp.transpose(ctrl, (2, 1, 0, 3)).reshape(K, F * T * 3)
    flat = jnp.dot(jnp.asarray(basis, ctrl.dtype), c, precision=jax.lax.Precision.HIGHEST)
    out = flat.reshape(basis.shape[0] * F, T * 3)[slot]                    # (N, 3T)
    return jnp.moveaxis(out.reshape(-1, T, 3), 1, 0)


def _evaluate(plan: SubstitutePlan, vertices) -> Subdivided:
    """(T, V, 3) -> :class:`Subdivided` of (T, N, 3); traceable (no input checks)."""
    faces = plan.source_faces
    if plan.method == "qas":
        lim = evaluate(plan.limit_plan, vertices)             # (T, V1, 3) limit points of M1
        ctrl = sp.qas_control(lim.positions[:, plan.qas_nodes])
        nctrl = sp.qas_control(lim.normals[:, plan.qas_nodes])
    else:
        p = vertices[:, faces]
        n = vertex_normals(vertices, faces)[:, faces]
        if plan.method == "linear":
            ctrl, nctrl = p, n
        elif plan.method == "phong":
            ctrl, nctrl = sp.phong_control(p, n, plan.alpha), n
        else:
            ctrl, nctrl = sp.pn_control(p, n), sp.pn_normal_control(p, n)
    return Subdivided(_grid(plan.basis, ctrl, plan.slot), sp.unit(_grid(plan.normal_basis, nctrl, plan.slot)))


@lru_cache(maxsize=64)
def _jitted(plan: SubstitutePlan):
    return jax.jit(lambda v: _evaluate(plan, v))


def _check_vertices(plan: SubstitutePlan, vertices):
    """Eager checks (shape, row count, float dtype, finite when concrete); returns a JAX array."""
    n = plan.num_source_vertices
    return check_vertex_frames(vertices, n, f"faces index {n} vertices (0..{n - 1}); pass exactly those rows")


def substitute(vertices, faces, *, method: str, level: int, alpha: float = 0.75) -> Subdivided:
    """Evaluate a substitute surface at the vertices of the level-L subdivision plan.

    Args:
        vertices: (V, 3) or (T, V, 3) float32/float64 control points (a leading frames axis is
            vmapped). Works under ``jax.jit`` and ``jax.vmap`` when ``faces`` is a NumPy array.
        faces: (F, 3) int NumPy triangles (static topology).
        method: ``"linear"`` (flat), ``"phong"`` (Phong tessellation, α = ``alpha``), ``"pn"``
            (PN triangles) or ``"qas"`` (quadratic approximation of the Loop surface).
        level: L >= 1 (``2**L`` segments per input edge).
        alpha: Phong's shape factor, 3/4 as in the paper.

    Returns:
        :class:`~jaxrtg.subdiv.Subdivided` (as ``evaluate``) with ``positions`` and unit
        ``normals`` of shape (N, 3) or (T, N, 3), N == ``plan(faces, level=L).num_vertices``, in the plan's welded order; the triangles are
        ``substitute_plan(faces, method=..., level=L).faces`` == ``plan(faces, level=L).faces``.

    Raises:
        InputError: unknown method, bad level, non-triangle faces, bad vertex array.
    """
    plan = substitute_plan(faces, method=method, level=level, alpha=alpha)
    v = _check_vertices(plan, vertices)
    out = _jitted(plan)(v if v.ndim == 3 else v[None])
    return out if v.ndim == 3 else Subdivided(out.positions[0], out.normals[0])
