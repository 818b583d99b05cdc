import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, strategies as st

from jaxrtg import InputError
from jaxrtg.scene import Camera, stack_cameras
from tests.helpers import assert_close


def _cam(eye=(1.0, 2.0, 5.0), target=(0.0, 0.0, 0.0), w=64, h=48, fov=50.0):
    return Camera.look_at(eye, target, [0, 1, 0], fov, w, h)


def test_axes_are_orthonormal_and_right_handed():
    cam = _cam()
    basis = np.stack([cam.right, cam.up, cam.forward])
    assert_close(basis @ basis.T, np.eye(3), atol=1e-6)
    assert_close(np.cross(cam.right, cam.up), -np.asarray(cam.forward), atol=1e-6)


def test_target_projects_to_image_centre_at_its_distance():
    cam = _cam()
    xy, depth = cam.project(np.array([[0.0, 0.0, 0.0]]))
    assert_close(xy[0], [32.0, 24.0], atol=1e-4)
    assert_close(depth[0], np.linalg.norm([1.0, 2.0, 5.0]), rtol=1e-6)


def test_pixel_convention_y_down_x_right():
    cam = Camera.look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 60.0, 40, 40)
    xy, _ = cam.project(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    assert xy[0, 0] > 20 and abs(float(xy[0, 1]) - 20) < 1e-4  # +x world is to the right
    assert xy[1, 1] < 20 and abs(float(xy[1, 0]) - 20) < 1e-4  # +y world is up, so smaller row


@given(st.lists(st.floats(0.0, 0.999), min_size=2, max_size=2), st.floats(0.5, 20.0))
def test_rays_pass_through_the_points_that_project_to_their_pixel(frac, t):
    """generate_rays is the inverse of project: o + t d projects back onto the same pixel."""
    cam = _cam()
    xy = np.array([[frac[0] * cam.width, frac[1] * cam.height]], np.float32)
    o, d = cam.generate_rays(xy)
    assert_close(np.linalg.norm(d, axis=-1), [1.0], atol=1e-6)
    p = o + t * d
    xy2, depth = cam.project(p)
    assert_close(xy2, xy, atol=2e-3)
    assert float(depth[0]) > 0


def test_vmap_over_stacked_cameras_equals_loop():
    cams = [_cam(eye=(np.cos(a) * 5, 1.0, np.sin(a) * 5)) for a in np.linspace(0, 3, 4)]
    stacked = stack_cameras(cams)
    pts = jnp.array([[0.1, 0.2, 0.3], [-0.5, 0.4, 0.0]])
    batched = jax.vmap(lambda c: c.project(pts)[0])(stacked)
    for i, c in enumerate(cams):
        assert_close(batched[i], c.project(pts)[0], atol=1e-5)


@pytest.mark.parametrize("kwargs, match", [
    (dict(eye=[0, 0, 0], target=[0, 0, 0]), "non-zero"),
    (dict(eye=[0, 0, 5], target=[0, 0, 0], up=[0, 0, 1]), "parallel"),
    (dict(fov=180.0), "fov_y_deg"),
    (dict(fov=0.0), "fov_y_deg"),
    (dict(w=0), "1 pixel"),
    (dict(eye=[np.nan, 0, 0]), "finite"),
])
def test_bad_cameras_raise(kwargs, match):
    args = dict(eye=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0], fov=45.0, w=8, h=8)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        Camera.look_at(args["eye"], args["target"], args["up"], args["fov"], args["w"], args["h"])


def test_bad_clip_planes_and_stack_sizes_raise():
    with pytest.raises(InputError, match="near"):
        Camera.look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 45.0, 8, 8, near=2.0, far=1.0)
    with pytest.raises(InputError, match="image size"):
        stack_cameras([_cam(w=8, h=8), _cam(w=16, h=8)])
