"""scene.from_mesh: one mesh -> a renderable Scene (materials, a light, a camera, a floor)."""

import numpy as np
import pytest

import jaxrtg as rtg
from jaxrtg import InputError
from jaxrtg.scene import DirectionalLight, Material, from_mesh


def test_quads_are_triangulated_and_get_a_light_and_a_camera():
    m = rtg.mesh.cube()  # 6 quads
    s = from_mesh(m)
    assert s.faces.shape == (12, 3) and s.face_material.tolist() == [0] * 12
    assert len(s.lights) == 1 and s.materials[0].name == "grey" and s.name == "cube"
    # the key light is outside the mesh's bounding box, and the camera sees the whole mesh
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    assert np.any((s.lights[0].position < lo) | (s.lights[0].position > hi))
    xy, depth = s.camera.project(m.vertices)
    xy = np.asarray(xy)
    assert np.all(np.asarray(depth) > 0)
    assert np.all((xy >= 0) & (xy <= [s.camera.width, s.camera.height]))


def test_key_light_gives_radiance_near_one_half_at_the_centre():
    m = rtg.mesh.icosahedron()
    s = from_mesh(m)
    light = s.lights[0]
    centre = (m.vertices.min(0) + m.vertices.max(0)) / 2
    d2 = float(np.sum((light.position - centre) ** 2))
    # a white Lambertian surface facing the light: L = (1/pi) * I / d^2
    assert light.intensity / d2 / np.pi == pytest.approx(1.5 / np.pi, rel=1e-9)


def test_floor_lies_under_the_mesh_and_faces_up():
    m = rtg.mesh.torus()
    s = from_mesh(m, floor=True, material=Material(diffuse=(0.5, 0.2, 0.1), name="clay"))
    floor = s.faces[s.face_material == 1]
    assert len(floor) == 2 and [mat.name for mat in s.materials] == ["clay", "floor"]
    tri = s.vertices[floor]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(normal[:, 1] > 0) and np.allclose(normal[:, [0, 2]], 0)
    assert np.all(tri[..., 1] < m.vertices[:, 1].min())
    # the floor extends past the mesh's footprint on every side
    assert tri[..., 0].min() < m.vertices[:, 0].min() and tri[..., 0].max() > m.vertices[:, 0].max()


def test_explicit_lights_and_errors():
    m = rtg.mesh.icosahedron()
    sun = DirectionalLight(direction=(0, -1, 0))
    assert from_mesh(m, lights=[sun]).lights == (sun,)
    assert from_mesh(m, lights=()).lights == ()
    with pytest.raises(InputError, match=r"lights\[0\] is a str"):
        from_mesh(m, lights=["sun"])
    with pytest.raises(InputError, match="has no faces"):
        from_mesh(rtg.mesh.Mesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), np.int32), name="empty"))


def test_the_scene_renders_lit(tmp_path):
    # what a user does next: rasterize and shade it; a lit scene is not black
    s = from_mesh(rtg.mesh.icosahedron(), floor=True, width=32, height=32)
    img, _ = rtg.aa.render(s, spp=1, method="single")
    img = np.asarray(img)
    assert img.shape == (32, 32, 3) and np.isfinite(img).all() and img.mean() > 0.02
