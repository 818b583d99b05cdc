"""Ordered one-rings: CCW order by face orientation and by geometry, boundary rings, errors."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg.mesh as M
from jaxrtg import InputError
from tests.conftest import shared_path
from tests.mesh.rings import check_ccw_geometry, check_rings

FILES = ["meshes/loop/hemisphere.off", "meshes/loop/vertex_onering.off", "meshes/quad/hole_capsule.off",
         "meshes/quad/suzanne_pmp.obj", "meshes/creases/opensubdiv/catmark_nonquads.obj",
         "meshes/creases/opensubdiv/catmark_lefthanded.obj", "meshes/creases/opensubdiv/loop_pole8.obj"]


@pytest.mark.parametrize("name", list(M.BUILTINS))
def test_rings_builtins(name):
    check_rings(M.BUILTINS[name]())


@pytest.mark.parametrize("rel", FILES)
def test_rings_files(rel):
    check_rings(M.load(shared_path(rel)))


@pytest.mark.parametrize("name", ["tetrahedron", "octahedron", "icosahedron", "cube", "cube_tri"])
def test_rings_ccw_around_outward_normal_convex(name):
    m = M.BUILTINS[name]()
    check_ccw_geometry(m, m.vertices)  # origin-centred convex solids: outward normal ~ position


@pytest.mark.parametrize("quads", [False, True])
def test_rings_ccw_grid_and_boundary_order(quads):
    m = M.grid(3, 2, quads=quads)
    check_ccw_geometry(m, np.tile([0.0, 0.0, 1.0], (m.num_vertices, 1)))
    r = M.one_rings(m)
    # Corner (0, 0): the ring starts across the bottom boundary edge (first CCW) and ends
    # across the left one.
    assert r.ring(0)[0] == 1 and r.ring(0)[-1] == 4
    ring5 = r.ring(5)  # interior vertex (1, 1)
    angles = np.unwrap(np.arctan2(*(m.vertices[ring5, 1::-1] - m.vertices[5, 1::-1]).T))
    assert np.all(np.diff(angles) > 0)


def test_octahedron_ring_is_explicit():
    # Vertex +z (4) of the octahedron seen from above: +x, +y, -x, -y counter-clockwise.
    r = M.one_rings(M.octahedron())
    ring = r.ring(4).tolist()
    k = ring.index(0)
    assert ring[k:] + ring[:k] == [0, 2, 1, 3]


def test_reversed_mesh_reverses_rings():
    m = M.irregular()
    r, rr = M.one_rings(m), M.one_rings(m.faces[:, ::-1])
    for v in range(m.num_vertices):
        a, b = r.ring(v).tolist(), rr.ring(v).tolist()[::-1]
        k = b.index(a[0])
        assert b[k:] + b[:k] == a


def test_one_ring_errors():
    with pytest.raises(InputError, match=r"half-edge \(0 -> 1\) is used by faces 0 and 1: non-manifold edge "
                                         "or inconsistent orientation"):
        M.one_rings(np.array([[0, 1, 2], [0, 1, 3]]))
    with pytest.raises(InputError, match=r"half-edge \(\d+ -> \d+\) is used by faces"):
        M.one_rings(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))  # three faces on edge (0, 1)
    with pytest.raises(InputError, match="vertex 0 is non-manifold: its faces form 2 separate fans"):
        M.one_rings(np.array([[0, 1, 2], [0, 3, 4]]))  # bow-tie
    tet = M.tetrahedron().faces
    double = np.concatenate([tet, np.where(tet == 0, 0, tet + 3)])  # two tetrahedra sharing vertex 0
    with pytest.raises(InputError, match="vertex 0 is non-manifold: its faces form more than one fan"):
        M.one_rings(double)
