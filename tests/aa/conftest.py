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
    """The Cornell box's own view at 12x9 (textured floor, specular blocks, walls, the lamp, edges):
    the view of ``jaxrtg aa cornell --width 12 --height 9``, so test_cli's renders reuse the
    compiled programs (and the very G-buffers' shapes) of test_render's."""
    return cornell_box(floor_texture="checker", specular_blocks=True, width=TINY[0], height=TINY[1]).camera


@pytest.fixture(scope="session")
def tiny_lights(cornell):
    """4 point lights: the grid of ``jaxrtg aa cornell --lights 4``."""
    from jaxrtg.aa import light_grid

    return light_grid(cornell, 4, height=0.8, spread=0.6)


@pytest.fixture(scope="session")
def tiny_gbuffers(cornell, tiny_camera):
    """{16: the 16-spp rotated G-buffer, 1: the 1-spp grid G-buffer} of the tiny view."""
    from jaxrtg.raster import gbuffer

    return {16: gbuffer(cornell, tiny_camera, spp=16), 1: gbuffer(cornell, tiny_camera, spp=1, pattern="grid")}


@pytest.fixture(scope="session")
def plane_scene():
    """One untextured triangle that fills the whole view, lit by one directional light."""
    verts = np.array([[-50.0, -50.0, 0.0], [50.0, -50.0, 0.0], [0.0, 80.0, 0.0]])
    cam = Camera.look_at([0.0, 0.0, -10.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0, 16, 12, near=0.1, far=100.0)
    light = DirectionalLight(direction=(0.3, -0.2, 1.0), intensity=2.0)
    return Scene(vertices=verts, faces=np.array([[0, 2, 1]]), face_material=np.array([0]),
                 materials=(Material(diffuse=(0.6, 0.5, 0.4)),), lights=(light,), camera=cam, name="plane")
