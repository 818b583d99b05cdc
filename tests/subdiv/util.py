"""Helpers shared by the subdivision tests: meshes, matching outputs to an oracle, libigl's S."""

from __future__ import annotations

import functools
import os

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

import jaxrtg
from reference import subdiv as ref_subdiv
from tests.conftest import shared_path

FULL = os.environ.get("JAXRTG_SLOW") == "full"

#: Triangle meshes of ../shared/data/meshes/loop the plan accepts (teapot_trimesh.stl has a
#: non-manifold vertex and is checked to be refused, see test_errors.py).
SMALL = ["libigl_cube.obj", "vertex_onering.off", "ico4.obj", "sphere_low.off", "hemisphere.off"]
LARGE = ["bumpy.off", "monsterfrog_tri.obj", "bigguy_tri.obj", "bunny.off"]
BUILTINS = ["tetrahedron", "octahedron", "icosahedron", "cube_tri", "torus_tri", "grid", "irregular"]


@functools.lru_cache(maxsize=None)
def mesh(name: str) -> jaxrtg.mesh.Mesh:
    """A shared mesh by file name, or a built-in by its BUILTINS name."""
    if name in jaxrtg.mesh.BUILTINS:
        return jaxrtg.mesh.BUILTINS[name]()
    return jaxrtg.mesh.load(shared_path("meshes", "loop", name))


def diagonal(V) -> float:
    V = np.asarray(V)
    return float(np.linalg.norm(V.max(0) - V.min(0)))


def match(ours, theirs, tol: float) -> np.ndarray:
    """Index into ``theirs`` of each row of ``ours``; asserts a bijection within ``tol``.

    Oracle points closer than ``tol`` to each other (symmetric random meshes can make two
    subdivided points coincide) are interchangeable: each such cluster must receive exactly as
    many of our points as it has members, which are then handed out in order.
    """
    ours, theirs = np.asarray(ours, np.float64), np.asarray(theirs, np.float64)
    assert ours.shape == theirs.shape, f"vertex count {ours.shape} != {theirs.shape}"
    tree = cKDTree(theirs)
    dist, idx = tree.query(ours)
    worst = int(np.argmax(dist))
    assert dist[worst] <= tol, f"vertex {worst} is {dist[worst]:.3e} from the oracle (tol {tol:.1e})"
    if len(np.unique(idx)) == len(idx):
        return idx
    rep = clusters(theirs, tol)
    group = rep[idx]
    out = idx.copy()
    for g in np.unique(group):
        mine = np.flatnonzero(group == g)
        members = np.flatnonzero(rep == g)
        assert len(mine) == len(members), f"{len(mine)} vertices match a cluster of {len(members)}"
        out[mine] = members
    assert len(np.unique(out)) == len(out), "matching is not one-to-one"
    return out


def canonical_faces(F) -> np.ndarray:
    """Faces rotated to their lexicographically smallest rotation (well defined when an index
    repeats), rows sorted (orientation kept)."""
    F = np.asarray(F, np.int64)
    d = F.shape[1]
    rots = np.stack([np.roll(F, -k, axis=1) for k in range(d)], 1)       # (F, d, d)
    best = np.zeros(len(F), np.int64)
    for k in range(1, d):
        a, b = rots[np.arange(len(F)), best], rots[:, k]
        diff = a != b
        first = np.argmax(diff, axis=1)
        less = diff.any(1) & (b[np.arange(len(F)), first] < a[np.arange(len(F)), first])
        best = np.where(less, k, best)
    F = rots[np.arange(len(F)), best]
    return F[np.lexsort(F.T[::-1])]


def clusters(points, tol: float) -> np.ndarray:
    """(N,) id of each point's cluster of points closer than ``tol`` (the smallest member)."""
    points = np.asarray(points, np.float64)
    rep = np.arange(len(points))
    for a, b in sorted(cKDTree(points).query_pairs(max(tol, 1e-300))):
        ra, rb = rep[a], rep[b]
        rep[rep == max(ra, rb)] = min(ra, rb)
    return rep


def assert_same_faces(ours_faces, ours_points, their_faces, their_points, tol: float) -> None:
    """Faces equal as vertex cycles after matching vertices by position (orientation kept);
    coincident vertices are compared by their cluster, so the matching may pick either."""
    idx = match(ours_points, their_points, tol)
    rep = clusters(their_points, tol)
    a = canonical_faces(rep[idx[np.asarray(ours_faces)]])
    b = canonical_faces(rep[np.asarray(their_faces)])
    assert a.shape == b.shape, f"face count {len(a)} != {len(b)}"
    diff = np.flatnonzero(np.any(a != b, axis=1))
    assert not len(diff), f"{len(diff)} faces differ, first {a[diff[0]].tolist()} vs {b[diff[0]].tolist()}"


def reference_subdivide(faces, vertices, level, **options):
    """(positions, faces) of the reference twin restricted to the vertices its faces use."""
    p = ref_subdiv.plan(faces, level=level, **options)
    P = ref_subdiv.evaluate(p, vertices).positions
    used = np.unique(p.faces)
    remap = np.full(p.num_vertices, -1)
    remap[used] = np.arange(len(used))
    return P[used], remap[p.faces]


def igl_matrix(faces, num_vertices: int, level: int) -> sp.csr_matrix:
    """libigl's ``loop_matrix`` composed ``level`` times: (N, V0) with S @ V == igl.loop(V, F, L)."""
    import igl

    F = np.asarray(faces, np.int64)
    S = sp.identity(num_vertices, format="csr")
    for _ in range(level):
        r = igl.loop_matrix(F, S.shape[0])
        Sk, F = r if isinstance(r, tuple) else (r, None)
        S = (sp.csr_matrix(Sk) @ S).tocsr()
    return S


GOLDEN_DIR = ("golden", "opensubdiv")


@functools.lru_cache(maxsize=None)
def golden_levels() -> dict[str, tuple[int, ...]]:
    """{shape: the levels OpenSubdiv's golden data holds} from
    ../shared/data/golden/opensubdiv/MANIFEST.tsv."""
    rows = shared_path(*GOLDEN_DIR, "MANIFEST.tsv").read_text().splitlines()[1:]
    cols = [r.split("\t") for r in rows if r.strip()]
    return {c[0]: tuple(int(x) for x in c[3].split()) for c in cols}


def golden_names() -> tuple[str, ...]:
    """Shapes of ../shared/data/golden/opensubdiv/MANIFEST.tsv."""
    return tuple(golden_levels())


def golden(name: str):
    """(mesh with its tags, OpenSubdiv's results) of a golden shape."""
    m = jaxrtg.mesh.load(shared_path("meshes", "creases", "opensubdiv", f"{name}.obj"))
    return m, np.load(shared_path(*GOLDEN_DIR, f"{name}.npz"))
