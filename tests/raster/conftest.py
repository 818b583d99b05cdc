"""Shared set-up for the rasterizer tests: one image size and padded shapes, so that the jitted
kernel compiles once per samples-per-pixel value and is reused by every test."""

from __future__ import annotations

import numpy as np
import pytest

from jaxrtg.scene import Camera

W, H = 32, 24
#: Every test pads to this many faces and (triangle, pixel) pairs: one compile per spp and dtype.
PAD = dict(min_faces=256, min_capacity=8192)


def camera(eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=60.0, *, near=1e-3, far=1e6, width=W, height=H):
    return Camera.look_at(eye, target, up, fov, width, height, near=near, far=far)


def builtin_in_view(name, offset, fov):
    """A built-in mesh as triangles (vertices, faces) and a camera at ``centre + radius * offset``
    looking at its bounding-box centre, z up."""
    import jaxrtg

    mesh = getattr(jaxrtg.mesh, name)()
    mesh = mesh if mesh.faces.shape[1] == 3 else mesh.triangulated()
    v = np.asarray(mesh.vertices)
    centre = 0.5 * (v.min(0) + v.max(0))
    radius = float(np.linalg.norm(v - centre, axis=1).max())
    cam = camera(centre + radius * np.asarray(offset), target=centre, up=(0.0, 0.0, 1.0), fov=fov)
    return v, mesh.faces, cam


def visible_part(a, b, mask):
    """Where ``mask``: a == b (ids)."""
    return np.asarray(a)[mask], np.asarray(b)[mask]


@pytest.fixture(scope="session")
def torus_tri():
    import jaxrtg

    m = jaxrtg.mesh.torus(quads=False)
    return np.asarray(m.vertices), np.asarray(m.faces)
