"""Omnidirectional shadow maps: a cube map of 6 faces per point light, rasterized in one call.

Each face is a 90-degree square :class:`~jaxrtg.scene.Camera` at the light; the six faces of
every light are stacked and go through the one rasterizer (``jaxrtg.raster.rasterize`` vmaps
its kernel over stacked cameras), one sample per texel at its centre. A texel stores the
rasterizer's depth: the distance along its face's axis (not the Euclidean distance).

Shadow test (:func:`cube_visibility`): a point x is lit by light l when its depth along the
major axis of x - l is at most the stored depth plus a **bias** of half a texel diagonal's
depth slope: ``z · (sqrt(2) / S) · min(tan(theta), 16) + 1e-4 · z``, theta the angle between
the surface normal and the direction to the light, S the face resolution. The first term is
how far a plane of that slope moves in depth across half a texel diagonal (the distance from
a point to the sample at its texel's centre), so a lit surface never shadows itself; the second
absorbs float32 rounding. The cost is light leaking over at most that distance at contact
edges.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.paraboloid import dot
from jaxrtg.raster import rasterize
from jaxrtg.scene.camera import Camera, stack_cameras

__all__ = ["CubeShadowMaps", "cube_cameras", "shadow_maps", "cube_visibility",
           "texel_solid_angles", "light_arrays"]

#: (forward, up) of the six faces: +x, -x, +y, -y, +z, -z
FACES = ((( 1, 0, 0), (0, 1, 0)), ((-1, 0, 0), (0, 1, 0)),
         (( 0, 1, 0), (0, 0, 1)), (( 0, -1, 0), (0, 0, 1)),
         (( 0, 0, 1), (0, 1, 0)), (( 0, 0, -1), (0, 1, 0)))
MAX_SLOPE = 16.0


def light_arrays(scene) -> tuple[np.ndarray, np.ndarray]:
    """(positions (L, 3) float64, radiant intensity times colour (L, 3) float64, W/sr)."""
    pos = np.stack([np.asarray(l.position, np.float64) for l in scene.lights])
    power = np.stack([l.intensity * np.asarray(l.color, np.float64) for l in scene.lights])
    return pos, power


def _clip(scene) -> tuple[float, float]:
    lo, hi = scene.bounds()
    diag = float(np.linalg.norm(hi - lo))
    return 1e-4 * diag, 4.0 * diag


def cube_cameras(positions, resolution: int, *, near: float, far: float) -> Camera:
    """(6 L) stacked 90-degree cameras of ``resolution``^2: light-major, faces in
    :data:`FACES` order."""
    cams = [Camera.look_at(p, np.asarray(p) + np.asarray(f, np.float64), u, 90.0, resolution,
                           resolution, near=near, far=far)
            for p in np.asarray(positions) for f, u in FACES]
    return stack_cameras(cams)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CubeShadowMaps:
    """Cube shadow maps of L point lights.

    Attributes:
        depth: (L, 6, S, S) float32 depth along each face's axis (scene units), +inf where
            nothing was hit.
        position: (L, 3) float32 light positions.
        resolution: S (static).
    """

    depth: jax.Array
    position: jax.Array
    resolution: int = dataclasses.field(metadata=dict(static=True), default=512)


def _check_resolution(resolution, name="resolution"):
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or resolution < 1:
        raise InputError(f"{name} must be an integer >= 1, got {resolution!r}")
    return int(resolution)


def rasterize_cubes(scene, resolution: int):
    """The one rasterizer over the 6 L cube faces: :class:`~jaxrtg.raster.GBuffer` with a
    leading (6 L,) axis, one sample per texel centre."""
    near, far = _clip(scene)
    cams = cube_cameras(light_arrays(scene)[0], resolution, near=near, far=far)
    return rasterize(scene.vertices, scene.faces, cams, spp=1, pattern="grid")


def shadow_maps(scene, *, resolution: int = 512) -> CubeShadowMaps:
    """Cube shadow maps of every point light of ``scene``, ``resolution``^2 texels per face.

    Example:
        >>> m = shadow_maps(jaxrtg.gi.gi_cornell_box(), resolution=64)      # doctest: +SKIP
        >>> m.depth.shape                                                    # doctest: +SKIP
        (1, 6, 64, 64)
    """
    s = _check_resolution(resolution)
    g = rasterize_cubes(scene, s)
    num = len(scene.lights)
    return CubeShadowMaps(g.depth[..., 0].reshape(num, 6, s, s),
                          jnp.asarray(light_arrays(scene)[0], jnp.float32), s)


def _face_frames():
    fwd = np.array([f for f, _ in FACES], np.float64)
    up = np.array([u for _, u in FACES], np.float64)
    right = np.cross(fwd, up)
    return right, up, fwd


_RIGHT, _UP, _FWD = (jnp.asarray(a, jnp.float32) for a in _face_frames())


def cube_lookup(v, resolution: int):
    """Face (...,) int32, texel (..., 2) int32 (x, y) and depth along the face axis (...,) of
    directions ``v`` (..., 3) from a light (same texel convention as the rasterizer)."""
    face = jnp.argmax(v @ _FWD.T, axis=-1)
    z = dot(v, _FWD[face])
    x = dot(v, _RIGHT[face]) / z
    y = dot(v, _UP[face]) / z
    px = jnp.clip(jnp.floor((x + 1.0) * 0.5 * resolution), 0, resolution - 1).astype(jnp.int32)
    py = jnp.clip(jnp.floor((1.0 - y) * 0.5 * resolution), 0, resolution - 1).astype(jnp.int32)
    return face.astype(jnp.int32), jnp.stack([px, py], axis=-1), z


def cube_visibility(maps: CubeShadowMaps, points, normals):
    """(L, N) float32 in {0, 1}: whether each of the ``points`` (N, 3) is lit by each light of ``maps`` according to
    the shadow maps, with the slope-scaled bias of the module docstring (``normals`` (N, 3)
    unit). Traceable."""
    s = maps.resolution

    def one(light, depth):
        v = points - light
        face, texel, z = cube_lookup(v, s)
        stored = depth[face, texel[..., 1], texel[..., 0]]
        dist = jnp.sqrt(dot(v, v))
        cos = jnp.clip(-dot(normals, v) / jnp.maximum(dist, 1e-30), 1e-6, 1.0)
        tan = jnp.minimum(jnp.sqrt(jnp.maximum(1.0 - cos * cos, 0.0)) / cos, MAX_SLOPE)
        bias = z * (math.sqrt(2.0) / s) * tan + 1e-4 * z
        return (z <= stored + bias).astype(jnp.float32)

    return jax.vmap(one)(maps.position, maps.depth)


def texel_solid_angles(resolution: int) -> np.ndarray:
    """(S, S) float64 exact solid angle of each texel of a cube face of S = ``resolution``
    texels a side (steradians; the six faces
    sum to 4 pi): for a texel [x0, x1] x [y0, y1] of the face at unit distance,
    F(x1, y1) - F(x0, y1) - F(x1, y0) + F(x0, y0), F(x, y) = atan2(x y, sqrt(x^2 + y^2 + 1))."""
    e = np.linspace(-1.0, 1.0, resolution + 1)
    x, y = np.meshgrid(e, e)
    f = np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))
    return f[1:, 1:] - f[1:, :-1] - f[:-1, 1:] + f[:-1, :-1]
