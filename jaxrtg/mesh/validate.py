"""``validate``: refuse meshes that the techniques cannot handle, naming the offending element."""

from __future__ import annotations

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.mesh import Mesh
from jaxrtg.mesh.corners import _corners
from jaxrtg.mesh.topology import edges, one_rings

#: Face sizes each subdivision scheme accepts. Catmull-Clark and bilinear take any polygon
#: (one step turns an n-gon into n quads, as OpenSubdiv does); Loop needs triangles.
SCHEMES = {"loop": (3,), "catmark": None, "bilinear": None}


def polygon_areas(vertices: np.ndarray, faces: np.ndarray, face_sizes: np.ndarray) -> np.ndarray:
    """(F,) float64 area of every (possibly non-planar) polygon of ``faces`` ((F, k) int, -1
    padded, ``face_sizes`` (F,) corners each) over ``vertices`` ((V, 3) float): half the norm of
    its Newell vector sum_i p_i x p_{i+1}."""
    c = _corners(faces, face_sizes)
    cross = np.cross(vertices[c.vertex], vertices[c.next])
    newell = np.zeros((len(faces), 3))
    np.add.at(newell, c.face, cross)
    return 0.5 * np.linalg.norm(newell, axis=1)


def validate(mesh: Mesh, *, scheme: str | None = None, area_tol: float = 1e-12) -> Mesh:
    """Check a mesh; raise :class:`jaxrtg.InputError` naming the first offending element.

    Checks, in order: finite coordinates (vertices, uv, normals); faces with at least 3
    corners; indices in range and non-negative; no vertex repeated within a face; no
    zero-area face (area <= ``area_tol`` times the squared bounding-box diagonal); no edge with
    more than two faces; consistent orientation (two faces traverse a shared edge in opposite
    directions); manifold vertices (each vertex's faces form one fan); crease and corner tags
    that name existing edges and vertices with sharpness >= 0; the face sizes ``scheme``
    accepts (see :data:`SCHEMES`). Unreferenced vertices are allowed.

    Args:
        mesh: the mesh.
        scheme: None, ``"loop"``, ``"catmark"`` or ``"bilinear"``.
        area_tol: relative zero-area threshold.

    Returns:
        The mesh, unchanged.

    Example:
        >>> from jaxrtg.mesh import cube
        >>> try:
        ...     validate(cube(), scheme="loop")
        ... except ValueError as e:
        ...     print(e)
        mesh 'cube': face 0 has 4 corners; scheme 'loop' needs triangles
    """
    name = f"mesh {mesh.name!r}"
    if scheme is not None and scheme not in SCHEMES:
        raise InputError(f"unknown scheme {scheme!r}; use one of {', '.join(SCHEMES)}")
    v, f, s = mesh.vertices, mesh.faces, mesh.face_sizes
    for key in ("vertices", "uv", "normals"):
        a = getattr(mesh, key)
        if a is not None and not np.all(np.isfinite(a)):
            bad = int(np.argwhere(~np.isfinite(a))[0, 0])
            raise InputError(f"{name}: {key} of vertex {bad} contain NaN or inf")
    if np.any(s < 3):
        bad = int(np.flatnonzero(s < 3)[0])
        raise InputError(f"{name}: face {bad} has {int(s[bad])} corners (need at least 3)")
    valid = np.arange(f.shape[1])[None, :] < s[:, None]
    for test, what in ((f < 0, "a negative index"), (f >= len(v), f"an index >= {len(v)} vertices")):
        hit = valid & test
        if hit.any():
            fi, ci = (int(x) for x in np.argwhere(hit)[0])
            raise InputError(f"{name}: face {fi} corner {ci} has {what} ({int(f[fi, ci])})")
    srt = np.sort(np.where(valid, f, -1 - np.arange(f.shape[1])[None, :]), axis=1)
    rep = np.any(srt[:, 1:] == srt[:, :-1], axis=1)
    if rep.any():
        fi = int(np.flatnonzero(rep)[0])
        row = srt[fi]
        vi = int(row[1:][row[1:] == row[:-1]][0])
        raise InputError(f"{name}: face {fi} repeats vertex {vi}")
    if len(f):
        diag2 = float(np.sum(np.ptp(v[np.unique(f[valid])], axis=0) ** 2))
        area = polygon_areas(v, f, s)
        deg = area <= area_tol * max(diag2, np.finfo(float).tiny)
        if deg.any():
            fi = int(np.flatnonzero(deg)[0])
            raise InputError(f"{name}: face {fi} is degenerate (area {area[fi]:.3g})")
    e = edges(f, s)
    if e.nonmanifold.any():
        ei = int(np.flatnonzero(e.nonmanifold)[0])
        a, b = (int(x) for x in e.vertices[ei])
        users = np.flatnonzero(np.any(e.face_edges == ei, axis=1)).tolist()
        shown = ", ".join(map(str, users[:6])) + (", ..." if len(users) > 6 else "")
        raise InputError(f"{name}: edge ({a}, {b}) is non-manifold: shared by {int(e.count[ei])} "
                         f"faces ({shown})")
    c = _corners(f, s)
    eid = e.face_edges[c.face, c.slot]
    forward = c.vertex < c.next
    n_fwd = np.bincount(eid, weights=forward, minlength=e.num_edges)
    same = (e.count == 2) & (n_fwd != 1)
    if same.any():
        ei = int(np.flatnonzero(same)[0])
        a, b = (int(x) for x in e.vertices[ei])
        f0, f1 = (int(x) for x in e.faces[ei])
        raise InputError(f"{name}: faces {f0} and {f1} traverse edge ({a}, {b}) in the same "
                         "direction: inconsistent orientation")
    try:
        one_rings(f, s, num_vertices=len(v))
    except InputError as err:
        raise InputError(f"{name}: {err}") from None
    _validate_tags(mesh, e, name)
    allowed = SCHEMES.get(scheme) if scheme else None
    if allowed is not None and not np.all(np.isin(s, allowed)):
        fi = int(np.flatnonzero(~np.isin(s, allowed))[0])
        raise InputError(f"{name}: face {fi} has {int(s[fi])} corners; scheme {scheme!r} needs triangles")
    return mesh


def _validate_tags(mesh: Mesh, e, name: str) -> None:
    nv = mesh.num_vertices
    for key, idx, sharp in (("crease", mesh.creases, mesh.crease_sharpness),
                            ("corner", mesh.corners, mesh.corner_sharpness)):
        flat = idx.reshape(len(idx), -1 if len(idx) else 1)
        out = np.any((flat < 0) | (flat >= nv), axis=1)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise InputError(f"{name}: {key} {i} names vertex outside [0, {nv}): {flat[i].tolist()}")
        neg = ~(sharp >= 0)
        if neg.any():
            i = int(np.flatnonzero(neg)[0])
            raise InputError(f"{name}: {key} {i} has sharpness {sharp[i]} (need >= 0)")
    if len(mesh.creases):
        key = lambda a, b: np.minimum(a, b).astype(np.int64) * nv + np.maximum(a, b)  # noqa: E731
        known = key(e.vertices[:, 0], e.vertices[:, 1])
        missing = ~np.isin(key(mesh.creases[:, 0], mesh.creases[:, 1]), known)
        if missing.any():
            i = int(np.flatnonzero(missing)[0])
            raise InputError(f"{name}: crease {i} ({int(mesh.creases[i, 0])}, "
                             f"{int(mesh.creases[i, 1])}) is not an edge of the mesh")
