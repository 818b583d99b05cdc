import numpy as np
import pytest

from jaxrtg import InputError
from jaxrtg.scene import (DirectionalLight, Material, PointLight, Scene, cornell_box, load,
                          pack_lights, from_srgb)
from jaxrtg.image import to_srgb
from tests.conftest import shared_path
from tests.helpers import assert_close


def _face_normals(scene):
    t = scene.vertices[scene.faces]
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), t.mean(axis=1)


def test_cornell_box_geometry_and_orientation():
    s = cornell_box()
    assert s.num_faces == 2 * (1 + 5 + 5 + 5)  # light, 5 room surfaces, 2 blocks of 5 quads
    n, c = _face_normals(s)
    names = [s.materials[m].name for m in s.face_material]
    lo, hi = s.bounds()
    assert_close(lo, [0, 0, 0], atol=1e-9)
    assert_close(hi, [556.0, 548.8, 559.2], atol=1e-9)
    # every non-block face of the room faces the room's centre; block faces face away from walls
    centre = (lo + hi) / 2
    for i in range(s.num_faces):
        if c[i][1] in (0.0, 548.8) or c[i][0] < 1 or c[i][0] > 549 or c[i][2] > 559:
            if names[i] != "light":
                assert np.dot(n[i], centre - c[i]) > 0, f"face {i} ({names[i]}) faces out of the room"
    light = [i for i in range(s.num_faces) if names[i] == "light"]
    assert all(n[i][1] < 0 for i in light)
    # the published camera looks at the back wall's centre region
    xy, depth = s.camera.project(np.array([[278.0, 273.0, 559.2]]))
    assert_close(xy[0], [s.camera.width / 2, s.camera.height / 2], atol=0.5)


def test_cornell_box_textured_floor_binds_texture_and_uv():
    s = cornell_box(floor_texture="checker")
    tids = s.material_table()["texture_id"]
    assert (tids >= 0).sum() == 1 and len(s.textures()) == 1
    assert s.uv is not None and s.uv.shape == (len(s.vertices), 2)


def test_load_shared_cornell_scenes():
    mc = load(shared_path("scenes", "cornell_box", "mcguire", "CornellBox-Original.obj"))
    assert mc.num_faces == 36  # 18 quads as triangle fans
    mats = {m.name: m for m in mc.materials}
    assert_close(mats["leftWall"].diffuse, [0.63, 0.065, 0.05])
    assert_close(mats["light"].emission, [17, 12, 4])
    assert len(mc.lights) == 1  # the emissive material became a point light below the lamp
    light_faces = mc.faces[mc.face_material == list(mats).index("light")]
    lamp = mc.vertices[light_faces.ravel()]
    assert mc.lights[0].position[1] < lamp[:, 1].max()
    orig = load(shared_path("scenes", "cornell_box", "original", "cornell_box.obj"))
    assert orig.num_faces == 36 and {m.name for m in orig.materials} == {"white", "red", "green", "light"}


def test_load_textured_spot_binds_png_as_linear_texture():
    obj = shared_path("scenes", "textured", "spot", "spot_triangulated.obj")
    png = shared_path("scenes", "textured", "spot", "spot_texture.png")
    s = load(obj, texture=png)
    assert s.num_faces == 5856 and s.uv is not None
    tex = s.materials[0].texture
    from jaxrtg.image import read
    raw = read(png)[..., :3]
    assert_close(to_srgb(tex), raw, atol=2e-3)  # decode/encode round trip


def test_srgb_round_trip():
    x = np.linspace(0, 1, 101)
    assert_close(from_srgb(to_srgb(x)), x, atol=1e-5)


def test_pack_lights():
    la = pack_lights([PointLight((1, 2, 3), (1, 0.5, 0), 2.0), DirectionalLight((0, -2, 0), intensity=3.0)])
    assert la.count == 2
    assert_close(la.colors, [[2, 1, 0], [3, 3, 3]])
    assert_close(la.positions[1], [0, 1, 0])  # towards the light
    assert la.directional.tolist() == [False, True]


@pytest.mark.parametrize("change, match", [
    (dict(vertices=np.full((3, 3), np.nan)), "NaN"),
    (dict(faces=np.array([[0, 1, 5]])), "face 0"),
    (dict(faces=np.array([[0, 1, 2, 0]])), r"\(F, 3\)"),
    (dict(face_material=np.array([3])), "face_material"),
    (dict(materials=()), "materials"),
    (dict(uv=np.zeros((2, 2))), "uv"),
    (dict(lights=("sun",)), "lights"),
])
def test_bad_scenes_raise(change, match):
    args = dict(vertices=np.eye(3), faces=np.array([[0, 1, 2]]), face_material=np.array([0]),
                materials=(Material(),))
    args.update(change)
    with pytest.raises(InputError, match=match):
        Scene(**args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(diffuse=(1, 1)), "diffuse"),
    (dict(specular=(-1, 0, 0)), "specular"),
    (dict(shininess=-2.0), "shininess"),
    (dict(texture=np.full((2, 2, 3), np.nan)), "NaN"),
])
def test_bad_materials_raise(kwargs, match):
    with pytest.raises(InputError, match=match):
        Material(**kwargs)


def test_bad_lights_and_files_raise(tmp_path):
    with pytest.raises(InputError, match="position"):
        PointLight((1, 2))
    with pytest.raises(InputError, match="non-zero"):
        DirectionalLight((0, 0, 0))
    with pytest.raises(InputError, match="not found"):
        load(tmp_path / "missing.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    with pytest.raises(InputError, match="bad.obj:3: face uses vertex 9 but the file has 2"):
        load(bad)
    # a NaN vertex is named by its line, not blamed on the camera derived from it
    bad.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match="bad.obj:2: 'v' line has a NaN"):
        load(bad)
