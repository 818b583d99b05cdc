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

This module checks the input and options; :mod:`~jaxrtg.subdiv.assemble` runs the steps above
and :mod:`~jaxrtg.subdiv.layout` holds the resulting :class:`Plan`. :func:`jaxrtg.subdiv.evaluate`
applies the plan to vertex positions under ``jax.jit``.
"""

from __future__ import annotations

import hashlib

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.assemble import build
from jaxrtg.subdiv.control import check_options, check_topology, read_faces, read_tags
from jaxrtg.subdiv.layout import Group, Plan
from jaxrtg.subdiv.memory import check_memory

__all__ = ["MAX_LEVEL", "Group", "Plan", "plan", "tag_options"]

MAX_LEVEL = 10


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
        hit = build(f, sizes, nv, tags, int(level), opts, cache_dir)
        if len(_PLANS) >= 16:
            _PLANS.pop(next(iter(_PLANS)))
        _PLANS[ident] = hit
    return hit
