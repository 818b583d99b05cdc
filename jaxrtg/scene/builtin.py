"""Built-in scenes, written as numbers here (not loaded from files)."""

from __future__ import annotations

import numpy as np

from jaxrtg.scene.camera import Camera
from jaxrtg.scene.lights import PointLight
from jaxrtg.scene.material import Material
from jaxrtg.scene.scene import Scene

# The Cornell box as published by the Cornell Program of Computer Graphics ("Cornell Box Data"),
# millimetres. Each entry: (material, [quad corners]). One deviation: the published lamp lies in
# the ceiling's plane (y = 548.8, the real box has a hole there), which z-fights in float32; it is
# lowered by half a millimetre.
_LAMP_Y = 548.3
_CORNELL_QUADS = {
    "light": [[[343.0, _LAMP_Y, 227.0], [343.0, _LAMP_Y, 332.0], [213.0, _LAMP_Y, 332.0], [213.0, _LAMP_Y, 227.0]]],
    "floor": [[[552.8, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 559.2], [549.6, 0.0, 559.2]]],
    "ceiling": [[[556.0, 548.8, 0.0], [556.0, 548.8, 559.2], [0.0, 548.8, 559.2], [0.0, 548.8, 0.0]]],
    "back": [[[549.6, 0.0, 559.2], [0.0, 0.0, 559.2], [0.0, 548.8, 559.2], [556.0, 548.8, 559.2]]],
    "green": [[[0.0, 0.0, 559.2], [0.0, 0.0, 0.0], [0.0, 548.8, 0.0], [0.0, 548.8, 559.2]]],
    "red": [[[552.8, 0.0, 0.0], [549.6, 0.0, 559.2], [556.0, 548.8, 559.2], [556.0, 548.8, 0.0]]],
    "short_block": [
        [[130.0, 165.0, 65.0], [82.0, 165.0, 225.0], [240.0, 165.0, 272.0], [290.0, 165.0, 114.0]],
        [[290.0, 0.0, 114.0], [290.0, 165.0, 114.0], [240.0, 165.0, 272.0], [240.0, 0.0, 272.0]],
        [[130.0, 0.0, 65.0], [130.0, 165.0, 65.0], [290.0, 165.0, 114.0], [290.0, 0.0, 114.0]],
        [[82.0, 0.0, 225.0], [82.0, 165.0, 225.0], [130.0, 165.0, 65.0], [130.0, 0.0, 65.0]],
        [[240.0, 0.0, 272.0], [240.0, 165.0, 272.0], [82.0, 165.0, 225.0], [82.0, 0.0, 225.0]],
    ],
    "tall_block": [
        [[423.0, 330.0, 247.0], [265.0, 330.0, 296.0], [314.0, 330.0, 456.0], [472.0, 330.0, 406.0]],
        [[423.0, 0.0, 247.0], [423.0, 330.0, 247.0], [472.0, 330.0, 406.0], [472.0, 0.0, 406.0]],
        [[472.0, 0.0, 406.0], [472.0, 330.0, 406.0], [314.0, 330.0, 456.0], [314.0, 0.0, 456.0]],
        [[314.0, 0.0, 456.0], [314.0, 330.0, 456.0], [265.0, 330.0, 296.0], [265.0, 0.0, 296.0]],
        [[265.0, 0.0, 296.0], [265.0, 330.0, 296.0], [423.0, 330.0, 247.0], [423.0, 0.0, 247.0]],
    ],
}
# Reflectances: the usual RGB reductions of the measured spectra.
_WHITE = (0.725, 0.71, 0.68)
_CORNELL_MATERIALS = {
    "white": Material(diffuse=_WHITE, name="white"),
    "red": Material(diffuse=(0.63, 0.065, 0.05), name="red"),
    "green": Material(diffuse=(0.14, 0.45, 0.091), name="green"),
    "light": Material(diffuse=(0.78, 0.78, 0.78), emission=(17.0, 12.0, 4.0), name="light"),
}
_SURFACE_MATERIAL = {"light": "light", "red": "red", "green": "green"}


def checker_texture(size: int = 256, checks: int = 16, *, lines: bool = True) -> np.ndarray:
    """A (size, size, 3) float32 checkerboard of ``checks`` × ``checks`` cells, with thin dark
    lines along the cell edges when ``lines``: high-frequency content that aliases visibly
    without proper texture filtering."""
    y, x = np.mgrid[0:size, 0:size]
    cell = size // checks
    board = ((x // cell + y // cell) % 2).astype(np.float32)
    tex = 0.15 + 0.7 * board
    if lines:
        tex = np.where((x % cell == 0) | (y % cell == 0), 0.05, tex)
    return np.repeat(tex[..., None], 3, axis=2).astype(np.float32)


def cornell_box(*, floor_texture: str | np.ndarray | None = None, light_intensity: float = 3.0e5,
                width: int = 256, height: int = 256, specular_blocks: bool = False,
                light_position=None, lamp: bool = True) -> Scene:
    """The Cornell box with its published camera and a point light just under the lamp.

    Args:
        floor_texture: None, ``"checker"`` (see :func:`checker_texture`) or an (H, W, C) array,
            mapped once over the floor.
        light_intensity: radiant intensity of the point light (W/sr; the box is in millimetres).
        width, height: size of the default camera's image.
        specular_blocks: give the two blocks a Blinn–Phong highlight (shininess 64).
        light_position: (3,) position of the point light (mm); default (278, 540, 279.5), just
            under the lamp. The default sits 8.8 mm under the ceiling, so the ceiling near it is
            lit almost singularly and one-bounce references are heavy-tailed; the GI tests use
            (278, 400, 279.5) (see docs/gi.md).
        lamp: include the emissive lamp quad (an area emitter: GI, which is lit by point lights
            only, wants ``lamp=False``).

    Quads are split into two triangles each; every quad owns its four vertices (flat normals,
    per-vertex uv). Faces are oriented so that their normals point into the room (walls) or out
    of the blocks.
    """
    materials = dict(_CORNELL_MATERIALS)
    if specular_blocks:
        materials["block"] = Material(diffuse=_WHITE, specular=(0.4, 0.4, 0.4), shininess=64.0, name="block")
    if floor_texture is not None:
        tex = checker_texture() if isinstance(floor_texture, str) and floor_texture == "checker" else floor_texture
        materials["floor"] = Material(diffuse=(1.0, 1.0, 1.0), texture=tex, name="floor")
    if not lamp:
        materials.pop("light")
    names = list(materials)
    room_centre = np.array([278.0, 274.4, 279.6])
    verts, faces, fmat, uvs = [], [], [], []
    for surface, quads in _CORNELL_QUADS.items():
        if surface == "light" and not lamp:
            continue
        mat = _SURFACE_MATERIAL.get(surface, "white")
        if surface.endswith("block") and specular_blocks:
            mat = "block"
        if surface == "floor" and floor_texture is not None:
            mat = "floor"
        block_centre = np.mean(np.concatenate([np.asarray(q) for q in quads]), axis=0)
        for quad in quads:
            q = np.asarray(quad, dtype=np.float64)
            n = np.cross(q[1] - q[0], q[2] - q[0])
            centre = q.mean(axis=0)
            if surface.endswith("block"):
                wanted = centre - block_centre  # out of the block
            elif surface == "light":
                wanted = np.array([0.0, -1.0, 0.0])  # the lamp faces down
            else:
                wanted = room_centre - centre  # into the room
            if np.dot(n, wanted) < 0:
                q = q[::-1]
            base = len(verts) * 4
            verts.append(q)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
            fmat += [names.index(mat)] * 2
            uvs.append(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    camera = Camera.look_at([278.0, 273.0, -800.0], [278.0, 273.0, 0.0], [0.0, 1.0, 0.0],
                            fov_y_deg=float(np.degrees(2 * np.arctan(0.0125 / 0.035))),
                            width=width, height=height, near=1.0, far=5000.0)
    position = (278.0, 540.0, 279.5) if light_position is None else light_position
    light = PointLight(position=position, color=(1.0, 0.9, 0.75), intensity=light_intensity)
    return Scene(vertices=np.concatenate(verts), faces=np.asarray(faces, np.int32),
                 face_material=np.asarray(fmat, np.int32), materials=tuple(materials[n] for n in names),
                 lights=(light,), uv=np.concatenate(uvs), camera=camera, name="cornell_box")
