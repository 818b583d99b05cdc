"""Bad input raises InputError naming the problem, before any work."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
import jaxrtg.gi as gi
from jaxrtg.scene import Camera, DirectionalLight, cornell_box
from tests.gi.conftest import MAPS


def test_scene_without_lights(scene):
    with pytest.raises(jaxrtg.InputError, match="no lights"):
        gi.render(scene.replace(lights=()), vpls=4)


def test_directional_light(scene):
    with pytest.raises(jaxrtg.InputError, match="lights\\[0\\] is a DirectionalLight"):
        gi.render(scene.replace(lights=(DirectionalLight((0, -1, 0)),)), vpls=4)


def test_nan_light_position(scene):
    light = scene.lights[0]
    object.__setattr__(bad := type(light)(light.position), "position", np.array([np.nan, 0, 0]))
    with pytest.raises(jaxrtg.InputError, match="lights\\[0\\] has a non-finite position"):
        gi.render(scene.replace(lights=(bad,)), vpls=4)


def test_emissive_material_is_refused():
    with pytest.raises(jaxrtg.InputError, match="material 3 \\('light'\\) is emissive"):
        gi.render(cornell_box(width=16, height=16), vpls=4)


def test_albedo_above_one(scene):
    mats = list(scene.materials)
    mats[1] = type(mats[1])(diffuse=(1.5, 0.1, 0.1), name="hot")
    with pytest.raises(jaxrtg.InputError, match="material 1 \\('hot'\\) has diffuse"):
        gi.render(scene.replace(materials=tuple(mats)), vpls=4)


@pytest.mark.parametrize("kw, match", [
    (dict(vpls=0), "vpls must be an integer >= 1"),
    (dict(vpls=-3), "vpls must be an integer >= 1"),
    (dict(ism_resolution=24), "ism_resolution must be a power of two"),
    (dict(visibility="rays"), "visibility must be one of"),
    (dict(points="random"), "points must be one of"),
    (dict(tau=0.0), "tau must be"),
    (dict(clamp=-1.0), "clamp must be"),
    (dict(spp=0), "spp must be"),
    (dict(method="photons"), "method must be 'ir' .* or 'pbgi'"),
])
def test_bad_options(scene, kw, match):
    with pytest.raises(jaxrtg.InputError, match=match):
        gi.render(scene, **kw)


def test_camera_inside_geometry(scene):
    # inside the tall block (x 265..472, y 0..330, z 247..456)
    cam = Camera.look_at([370, 150, 350], [370, 150, 600], [0, 1, 0], 60.0, 16, 16)
    with pytest.raises(jaxrtg.InputError, match="inside geometry"):
        gi.render(scene, cam, vpls=4)


def test_counts_and_resolutions_of_the_parts(scene, ism_inputs):
    with pytest.raises(jaxrtg.InputError, match="n must be an integer >= 1"):
        gi.surfels(scene, 0)
    rsm = gi.reflective_shadow_maps(scene, resolution=MAPS)
    with pytest.raises(jaxrtg.InputError, match="n must be an integer >= 1"):
        gi.sample_vpls(rsm, 0)
    tree, vpls, *_ = ism_inputs
    with pytest.raises(jaxrtg.InputError, match="power of two"):
        gi.ism(tree, vpls, 12)
    with pytest.raises(jaxrtg.InputError, match="resolution must be an integer >= 1"):
        gi.shadow_maps(scene, resolution=0)
