"""One-ring checks shared by the example tests and the property tests."""

from __future__ import annotations

import numpy as np

import jaxrtg.mesh as M
from tests.mesh import brute


def check_rings(m) -> M.OneRings:
    """Every ring is ordered CCW *by the face orientation*: ring face j has corner v with
    next == ring[j] and prev == ring[j + 1]; boundary rings start and end on boundary edges."""
    polys = brute.polygons(m)
    ef = brute.edge_faces(polys)
    nb = brute.neighbours(polys)
    incident = {}
    for f, p in enumerate(polys):
        for v in p:
            incident.setdefault(v, []).append(f)
    r = M.one_rings(m)
    assert r.offsets.shape == r.ring_face_offsets.shape == (m.num_vertices + 1,)
    for v in range(m.num_vertices):
        ring, faces = r.ring(v).tolist(), r.faces_of(v).tolist()
        corners = r.ring_corners[r.ring_face_offsets[v]:r.ring_face_offsets[v + 1]].tolist()
        assert sorted(faces) == sorted(incident.get(v, []))
        assert set(ring) == nb.get(v, set()) and len(ring) == len(set(ring)) == r.valence[v]
        if not faces:
            assert not r.boundary[v]
            continue
        on_bnd = any(len(ef[(min(v, w), max(v, w))]) == 1 for w in ring)
        assert bool(r.boundary[v]) == on_bnd
        assert len(ring) == len(faces) + int(on_bnd)
        for j, (f, c) in enumerate(zip(faces, corners)):
            p = polys[f]
            assert p[c] == v
            assert p[(c + 1) % len(p)] == ring[j]
            assert p[c - 1] == ring[(j + 1) % len(ring)]
        if on_bnd:
            assert len(ef[(min(v, ring[0]), max(v, ring[0]))]) == 1
            assert len(ef[(min(v, ring[-1]), max(v, ring[-1]))]) == 1
            assert all(len(ef[(min(v, w), max(v, w))]) == 2 for w in ring[1:-1])
        else:
            assert faces[0] == min(faces)  # interior rings start in the lowest face
    return r


def check_ccw_geometry(m, normals: np.ndarray) -> None:
    """Consecutive ring neighbours turn counter-clockwise about ``normals`` (V, 3)."""
    r = M.one_rings(m)
    x = m.vertices
    for v in range(m.num_vertices):
        ring = r.ring(v)
        pairs = len(ring) if not r.boundary[v] else len(ring) - 1
        for j in range(pairs):
            a, b = x[ring[j]] - x[v], x[ring[(j + 1) % len(ring)]] - x[v]
            assert np.dot(np.cross(a, b), normals[v]) > 0, (v, j)
