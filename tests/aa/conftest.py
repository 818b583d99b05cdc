"""Shared, session-scoped scenes and G-buffers for the anti-aliasing tests (small fixed shapes, so
jitted stages compile once per shape for the whole room)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxrtg.scene import Camera, DirectionalLight, Material, Scene, cornell_box

#: Image sizes used across the room: tiny for NumPy references, small for quality figures.
TINY = (12, 9)
QUALITY = (96, 72)


@pytest.fixture(scope="session")
def cornell():
    """The built-in Cornell box with the checker floor and specular blocks, default camera."""
    return cornell_box(floor_texture="checker", specular_blocks=True, width=QUALITY[0], height=QUALITY[1])


@pytest.fixture(scope="session")
def tiny_camera():
    """A 12x9 view of the Cornell box's floor, blocks and back wall (textured, specular, edges)."""
    return Camera.look_at([278.0, 250.0, -300.0], [278.0, 120.0, 300.0], [0.0, 1.0, 0.0], 38.0,
                          TINY[0], TINY[1], near=1.0, far=5000.0)


@pytest.fixture(scope="session")
def plane_scene():
    """One untextured triangle that fills the whole view, lit by one directional light."""
    verts = np.array([[-50.0, -50.0, 0.0], [50.0, -50.0, 0.0], [0.0, 80.0, 0.0]])
    cam = Camera.look_at([0.0, 0.0, -10.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0, 16, 12, near=0.1, far=100.0)
    light = DirectionalLight(direction=(0.3, -0.2, 1.0), intensity=2.0)
    return Scene(vertices=verts, faces=np.array([[0, 2, 1]]), face_material=np.array([0]),
                 materials=(Material(diffuse=(0.6, 0.5, 0.4)),), lights=(light,), camera=cam, name="plane")
