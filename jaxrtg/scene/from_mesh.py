"""``from_mesh``: a renderable :class:`Scene` from one mesh, without hand-assembling its fields."""

from __future__ import annotations

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.scene.lights import DirectionalLight, PointLight
from jaxrtg.scene.load import default_camera
from jaxrtg.scene.material import Material
from jaxrtg.scene.scene import Scene

#: Default material: a light grey Lambertian surface.
GREY = Material(diffuse=(0.8, 0.8, 0.8), name="grey")
#: Material of the optional floor.
FLOOR = Material(diffuse=(0.7, 0.7, 0.7), name="floor")


def key_light(vertices, camera) -> PointLight:
    """A white point light above and beside ``camera``, one bounding-box diagonal from the
    centre of the box of ``vertices`` ((V, 3) float), bright enough that a white surface facing it at the centre has radiance ≈ 0.5
    (irradiance ``I / d²`` with ``I = 1.5 d²``, times albedo/π)."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v.min(0), v.max(0)
    centre, diag = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)), 1e-6)
    eye = np.asarray(camera.eye, np.float64)
    view = (eye - centre) / max(np.linalg.norm(eye - centre), 1e-30)
    up = np.array([0.0, 1.0, 0.0])
    side = np.cross(up, view)
    side = side / max(np.linalg.norm(side), 1e-30)
    direction = view + 0.8 * up + 0.5 * side
    position = centre + diag * direction / np.linalg.norm(direction)
    return PointLight(position=position, color=(1.0, 1.0, 1.0), intensity=1.5 * diag**2)


def _floor_quad(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A square under the mesh (y up): three times its footprint, just below its lowest point,
    facing up (counter-clockwise seen from +y)."""
    lo, hi = v.min(0), v.max(0)
    centre, half = (lo + hi) / 2, 1.5 * max(hi[0] - lo[0], hi[2] - lo[2], 1e-6)
    y = lo[1] - 1e-4 * max(float(np.linalg.norm(hi - lo)), 1e-6)
    x0, x1, z0, z1 = centre[0] - half, centre[0] + half, centre[2] - half, centre[2] + half
    quad = np.array([[x0, y, z0], [x0, y, z1], [x1, y, z1], [x1, y, z0]])
    return quad, np.array([[0, 1, 2], [0, 2, 3]])


def from_mesh(mesh, *, material: Material | None = None, lights=None, floor: bool = False,
              width: int = 256, height: int = 256, name: str | None = None) -> Scene:
    """A :class:`Scene` holding one mesh (polygons fan-triangulated), ready to render.

    Args:
        mesh: a :class:`jaxrtg.mesh.Mesh` (its ``uv`` and ``normals`` are kept when present).
        material: the mesh's :class:`Material` (default :data:`GREY`, diffuse 0.8).
        lights: a sequence of :class:`PointLight` / :class:`DirectionalLight`; ``None`` gives one
            :func:`key_light`; ``()`` gives none (renderers then show only emission).
        floor: add a floor quad under the mesh (y is up), material :data:`FLOOR`, three times
            the mesh's footprint, so the scene catches shadows and bounced light.
        width, height: image size of the default camera (:func:`default_camera`, framing the
            mesh's bounding box from the +z side).
        name: the scene's name (default: the mesh's).

    Returns:
        Scene with ``face_material`` 0 for the mesh's triangles and 1 for the floor's.

    Raises:
        InputError: a mesh without faces, or lights that are not light objects.

    Example:
        >>> import jaxrtg as rtg
        >>> s = rtg.scene.from_mesh(rtg.mesh.icosahedron(), floor=True)
        >>> s.faces.shape, len(s.materials), len(s.lights)
        ((22, 3), 2, 1)
    """
    tri = mesh.triangulated()
    if tri.num_faces == 0:
        raise InputError(f"mesh {mesh.name!r} has no faces")
    vertices = np.asarray(tri.vertices, np.float64)
    faces = np.asarray(tri.faces, np.int64)
    materials = [material or GREY]
    face_material = np.zeros(len(faces), np.int32)
    uv = None if tri.uv is None else np.asarray(tri.uv, np.float64)
    normals = None if tri.normals is None else np.asarray(tri.normals, np.float64)
    camera = default_camera(vertices, width=width, height=height)
    if floor:
        quad, qf = _floor_quad(vertices)
        faces = np.concatenate([faces, qf + len(vertices)])
        vertices = np.concatenate([vertices, quad])
        face_material = np.concatenate([face_material, np.ones(2, np.int32)])
        materials.append(FLOOR)
        if uv is not None:
            uv = np.concatenate([uv, np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])])
        if normals is not None:
            normals = np.concatenate([normals, np.tile([0.0, 1.0, 0.0], (4, 1))])
    if lights is None:
        lights = (key_light(vertices, camera),)
    lights = tuple(lights)
    for i, light in enumerate(lights):
        if not isinstance(light, (PointLight, DirectionalLight)):
            raise InputError(f"lights[{i}] is a {type(light).__name__}, not a PointLight/DirectionalLight")
    return Scene(vertices=vertices, faces=faces, face_material=face_material,
                 materials=tuple(materials), lights=lights, uv=uv, normals=normals, camera=camera,
                 name=name or mesh.name)
