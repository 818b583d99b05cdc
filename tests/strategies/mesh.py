"""Hypothesis strategies for meshes and cameras.

- :func:`convex_hulls`: closed triangle meshes, convex hulls of random points, faces oriented
  outward (genus 0).
- :func:`flipped_meshes`: built-in closed triangle meshes after random edge flips that keep the
  mesh manifold and consistently oriented.
- :func:`open_meshes`: closed meshes with faces removed, still manifold (no bow-tie vertex).
- :func:`quad_meshes`: tori and grids of random resolution with jittered vertices.
- :func:`mixed_meshes`: quad meshes with some quads split into triangles (padded polygons).
- :func:`closed_triangle_meshes`, :func:`manifold_meshes`: unions of the above.
- :func:`cameras_looking_at`: a (mesh, Camera) pair with the camera aimed at the mesh's centre.

Draws are seeded NumPy generators (fast, shrink on the seed); every mesh is valid under
``jaxrtg.mesh.validate``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from jaxrtg.mesh import Mesh, grid, icosahedron, irregular, nonmanifold_vertices, octahedron, torus

_SEED = st.integers(0, 2**32 - 1)


def hull_mesh(points: np.ndarray, name: str = "hull") -> Mesh:
    """Convex hull of (N, 3) points as an outward-oriented triangle mesh over the hull vertices
    (in order of first use)."""
    hull = ConvexHull(points)
    tri = hull.simplices.copy()
    p = points[tri]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    inward = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    tri[inward] = tri[inward, ::-1]
    used, inverse = np.unique(tri, return_inverse=True)
    return Mesh(vertices=points[used], faces=inverse.reshape(-1, 3), name=name)


@st.composite
def convex_hulls(draw, min_points: int = 4, max_points: int = 40) -> Mesh:
    """Closed convex triangle meshes: hulls of random points near the unit sphere."""
    n = draw(st.integers(min_points, max_points))
    rng = np.random.default_rng(draw(_SEED))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    radius = rng.uniform(0.6, 1.0, size=(n, 1))
    return hull_mesh(d * radius, name=f"hull{n}")


def _flip_candidates(faces: np.ndarray) -> list[tuple[int, int, int, int, int, int]]:
    """(t1, t2, a, b, c, d) for interior edges (a,b) with (a,b,c) in t1 and (b,a,d) in t2 whose
    flip keeps the mesh manifold: valences of a, b stay >= 3, c-d not already an edge."""
    half = {}
    for t, tri in enumerate(faces.tolist()):
        for k in range(3):
            half[(tri[k], tri[(k + 1) % 3])] = (t, tri[(k + 2) % 3])
    degree = np.bincount(np.array([a for a, _ in half]), minlength=faces.max() + 1)
    out = []
    for (a, b), (t1, c) in half.items():
        if a < b and (b, a) in half:
            t2, d = half[(b, a)]
            if c != d and (c, d) not in half and (d, c) not in half and degree[a] > 3 and degree[b] > 3:
                out.append((t1, t2, a, b, c, d))
    return out


@st.composite
def flipped_meshes(draw, max_flips: int = 8) -> Mesh:
    """Built-in closed triangle meshes after up to ``max_flips`` random valid edge flips."""
    base = draw(st.sampled_from([icosahedron, octahedron, irregular, lambda: torus(7, 5, quads=False)]))()
    faces = np.array(base.faces)
    rng = np.random.default_rng(draw(_SEED))
    for _ in range(draw(st.integers(0, max_flips))):
        cand = _flip_candidates(faces)
        if not cand:
            break
        t1, t2, a, b, c, d = cand[rng.integers(len(cand))]
        p = base.vertices[[[a, d, c], [d, b, c]]]
        area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        if area.min() > 1e-6:  # skip flips that would make a (nearly) collinear triangle
            faces[t1], faces[t2] = [a, d, c], [d, b, c]
    return Mesh(vertices=base.vertices, faces=faces, name=base.name + "_flipped")


@st.composite
def closed_triangle_meshes(draw) -> Mesh:
    """Convex hulls or flipped built-ins."""
    return draw(st.one_of(convex_hulls(), flipped_meshes()))


@st.composite
def quad_meshes(draw, jitter: float = 0.2) -> Mesh:
    """Tori (closed, genus 1) or open grids of quads, vertices jittered by up to ``jitter``
    times the smallest edge length (small enough to keep every quad non-degenerate)."""
    rng = np.random.default_rng(draw(_SEED))
    if draw(st.booleans()):
        n_major, n_minor = draw(st.integers(3, 10)), draw(st.integers(3, 8))
        m = torus(n_major, n_minor, 1.0, 0.4)
        spacing = min(2 * np.pi * 0.6 / n_major, 2 * np.pi * 0.4 / n_minor) * 0.5
    else:
        nx, ny = draw(st.integers(1, 7)), draw(st.integers(1, 7))
        m = grid(nx, ny, quads=True)
        spacing = min(1 / nx, 1 / ny)
    v = m.vertices + rng.uniform(-1, 1, m.vertices.shape) * jitter * spacing
    return m.replace(vertices=v, name=m.name + "_jitter")


@st.composite
def mixed_meshes(draw) -> Mesh:
    """Quad meshes with a random subset of quads split along (0, 2): padded polygon faces."""
    m = draw(quad_meshes())
    rng = np.random.default_rng(draw(_SEED))
    split = rng.random(m.num_faces) < 0.4
    polys = []
    for f, q in enumerate(m.faces.tolist()):
        polys += [q[:3], [q[0], q[2], q[3]]] if split[f] else [q]
    return Mesh.from_polygons(m.vertices, polys, name=m.name + "_mixed")


@st.composite
def open_meshes(draw, max_removed: int = 6) -> Mesh:
    """A closed mesh (hull, flipped built-in or torus) with 1..max_removed faces removed; a
    removal that would leave a non-manifold vertex or an empty mesh is skipped."""
    m = draw(st.one_of(convex_hulls(min_points=6), flipped_meshes(), quad_meshes()))
    rng = np.random.default_rng(draw(_SEED))
    polys = m.polygons()
    for _ in range(draw(st.integers(1, max_removed))):
        if len(polys) <= 2:
            break
        i = int(rng.integers(len(polys)))
        trial = polys[:i] + polys[i + 1:]
        probe = Mesh.from_polygons(m.vertices, trial)
        if len(nonmanifold_vertices(probe)) == 0:
            polys = trial
    return Mesh.from_polygons(m.vertices, polys, name=m.name + "_open")


@st.composite
def manifold_meshes(draw) -> Mesh:
    """Any of the strategies above: closed or open, triangles, quads or mixed."""
    return draw(st.one_of(convex_hulls(), flipped_meshes(), quad_meshes(), mixed_meshes(), open_meshes()))


@st.composite
def cameras_looking_at(draw, meshes=None, width: int = 32, height: int = 24):
    """(mesh, camera): the camera sits outside the mesh's bounding sphere, 1.5 to 4 radii from
    its centre, looks at the centre, field of view 20 to 90 degrees."""
    from jaxrtg.scene import Camera

    mesh = draw(meshes if meshes is not None else manifold_meshes())
    rng = np.random.default_rng(draw(_SEED))
    center = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    radius = float(np.linalg.norm(mesh.vertices - center, axis=1).max())
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    eye = center + d * radius * rng.uniform(1.5, 4.0)
    up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    fov = draw(st.floats(20.0, 90.0))
    return mesh, Camera.look_at(eye, center, up, fov, width, height)
