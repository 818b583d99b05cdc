"""Helpers shared by the subdivision tests: meshes, matching outputs to an oracle, libigl's S."""

from __future__ import annotations

import functools
import os

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

import jaxrtg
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
    rep = np.arange(len(theirs))
    for a, b in sorted(tree.query_pairs(max(tol, 1e-300))):
        ra, rb = rep[a], rep[b]
        rep[rep == max(ra, rb)] = min(ra, rb)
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
    """Faces rotated to start at their smallest index, rows sorted (orientation kept)."""
    F = np.asarray(F, np.int64)
    r = np.argmin(F, axis=1)
    F = np.stack([F[np.arange(len(F)), (r + k) % 3] for k in range(3)], 1)
    return F[np.lexsort(F.T[::-1])]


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
