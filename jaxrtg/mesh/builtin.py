"""Procedural built-in meshes: deterministic, consistently oriented (outward for closed ones).

They keep the demo and most tests self-contained; files from ``../shared/data`` are the real
data.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.mesh import Mesh


def _outward(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Reverse the faces of a convex, origin-centred polyhedron whose normal points inward."""
    p = vertices[faces]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    inward = np.einsum("ij,ij->i", normal, p.mean(axis=1) - vertices.mean(axis=0)) < 0
    out = faces.copy()
    out[inward] = out[inward, ::-1]
    return out


def tetrahedron() -> Mesh:
    """Regular tetrahedron: 4 vertices on the unit sphere, 4 outward triangles.

    Example:
        >>> tetrahedron().faces.shape
        (4, 3)
    """
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float) / np.sqrt(3.0)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    return Mesh(vertices=v, faces=_outward(v, f), name="tetrahedron")


def octahedron() -> Mesh:
    """Regular octahedron: vertices ±x, ±y, ±z; 8 outward triangles, all valences 4."""
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[x, y, z] for x in (0, 1) for y in (2, 3) for z in (4, 5)])
    return Mesh(vertices=v, faces=_outward(v, f), name="octahedron")


def icosahedron() -> Mesh:
    """Regular icosahedron on the unit sphere: 12 vertices (valence 5), 20 outward triangles."""
    t = (1.0 + np.sqrt(5.0)) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    return Mesh(vertices=v, faces=_outward(v, f), name="icosahedron")


def cube(*, quads: bool = True) -> Mesh:
    """The cube [-1, 1]^3: 8 vertices (vertex ``i`` has bits x, y, z), 6 outward quads ((6, 4)
    faces), or 12 triangles (each quad fan-split at its corner 0) with ``quads=False``."""
    v = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float) * 2 - 1
    f = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    m = Mesh(vertices=v, faces=_outward(v, f), name="cube")
    return m if quads else m.triangulated().replace(name="cube_tri")


def torus(n_major: int = 16, n_minor: int = 8, major: float = 1.0, minor: float = 0.35, *,
          quads: bool = True) -> Mesh:
    """A torus around the z axis: ``n_major * n_minor`` vertices, regular (all valences 4 for
    quads, 6 for triangles), genus 1.

    Vertex ``i * n_minor + j`` sits at angle ``2 pi i / n_major`` around z and ``2 pi j /
    n_minor`` around the tube. Each quad (i, j), (i+1, j), (i+1, j+1), (i, j+1) faces outward;
    ``quads=False`` splits it into (a, b, c), (a, c, d).

    Raises:
        InputError: ``n_major`` or ``n_minor`` below 3, or radii not ``major > minor > 0``.
    """
    if n_major < 3 or n_minor < 3:
        raise InputError(f"torus needs n_major >= 3 and n_minor >= 3, got {n_major}, {n_minor}")
    if not (major > minor > 0):
        raise InputError(f"torus needs major > minor > 0, got major={major}, minor={minor}")
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    u, w = 2 * np.pi * i / n_major, 2 * np.pi * j / n_minor
    ring = major + minor * np.cos(w)
    v = np.stack([ring * np.cos(u), ring * np.sin(u), minor * np.sin(w)], -1).reshape(-1, 3)
    idx = lambda a, b: (a % n_major) * n_minor + (b % n_minor)  # noqa: E731
    quad = np.stack([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)], -1).reshape(-1, 4)
    name = f"torus_{n_major}x{n_minor}"
    if quads:
        return Mesh(vertices=v, faces=quad, name=name)
    tris = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    return Mesh(vertices=v, faces=tris, name=name + "_tri")


def grid(nx: int = 4, ny: int = 4, *, quads: bool = False) -> Mesh:
    """An open ``nx`` by ``ny`` cell grid over [0, 1]^2 in the z = 0 plane, facing +z.

    Vertex ``j * (nx + 1) + i`` is at (i / nx, j / ny, 0). Each cell is one quad or two triangles
    (a, b, c), (a, c, d) (``quads=False``), so interior vertices are regular (valence 6 or 4).

    Raises:
        InputError: ``nx`` or ``ny`` below 1.
    """
    if nx < 1 or ny < 1:
        raise InputError(f"grid needs nx >= 1 and ny >= 1, got {nx}, {ny}")
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="xy")
    v = np.stack([i / nx, j / ny, np.zeros_like(i, float)], -1).reshape(-1, 3)
    ci, cj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    a = cj * (nx + 1) + ci
    quad = np.stack([a, a + 1, a + nx + 2, a + nx + 1], -1).reshape(-1, 4)
    name = f"grid_{nx}x{ny}"
    if quads:
        return Mesh(vertices=v, faces=quad, name=name)
    tris = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    return Mesh(vertices=v, faces=tris, name=name + "_tri")


def _flip(faces: np.ndarray, a: int, b: int) -> np.ndarray:
    """Flip edge (a, b) of a consistently oriented triangle mesh: (a,b,c),(b,a,d) -> (a,d,c),(d,b,c)."""
    fwd = [t for t in range(len(faces)) if any(faces[t, k] == a and faces[t, (k + 1) % 3] == b for k in range(3))]
    bwd = [t for t in range(len(faces)) if any(faces[t, k] == b and faces[t, (k + 1) % 3] == a for k in range(3))]
    t1, t2 = fwd[0], bwd[0]
    c = int(np.setdiff1d(faces[t1], [a, b])[0])
    d = int(np.setdiff1d(faces[t2], [a, b])[0])
    out = faces.copy()
    out[t1], out[t2] = [a, d, c], [d, b, c]
    return out


def irregular() -> Mesh:
    """A closed genus-1 triangle mesh with interior valences 3, 4, 5, 6, 7 and 8 (256 faces).

    Built from ``torus(16, 8, 1.0, 0.45, quads=False)`` (all valence 6; near the top of the tube
    its edges are about equally long) by flipping edges whose two triangles form a convex
    parallelogram in the torus parameters, all near the top circle: vertex (2, 2) loses three
    alternate edges (valence 3), vertex (7, 2) two (valence 4), vertex (12, 2) gains two across
    opposite link edges (valence 8); the flipped edges' other endpoints give valences 5 and 7.
    Vertex (i, j) is ``i * 8 + j``.
    """
    base = torus(16, 8, 1.0, 0.45, quads=False)
    vid = lambda i, j: (i % 16) * 8 + (j % 8)  # noqa: E731
    f = np.array(base.faces)
    flips = [((2, 2), (3, 2)), ((2, 2), (2, 3)), ((2, 2), (1, 1)),     # -> valence 3
             ((7, 2), (8, 2)), ((7, 2), (7, 3)),                        # -> valence 4
             ((13, 2), (13, 3)), ((11, 2), (11, 1))]                    # (12, 2) -> valence 8
    for p, q in flips:
        f = _flip(f, vid(*p), vid(*q))
    return Mesh(vertices=base.vertices, faces=f, name="irregular")


def _named(name: str, make):
    def builtin() -> Mesh:
        return make().replace(name=name)
    builtin.__doc__ = f"The built-in mesh {name!r} (named so, as ``--builtin`` accepts it)."
    return builtin


#: Built-in meshes by name; each makes a fresh :class:`Mesh` whose ``name`` is its key here, the
#: name ``jaxrtg mesh-info --builtin`` accepts.
BUILTINS = {name: _named(name, make) for name, make in {
    "tetrahedron": tetrahedron,
    "octahedron": octahedron,
    "icosahedron": icosahedron,
    "cube": cube,
    "cube_tri": lambda: cube(quads=False),
    "torus": torus,
    "torus_tri": lambda: torus(quads=False),
    "grid": grid,
    "grid_quad": lambda: grid(quads=True),
    "irregular": irregular,
}.items()}
