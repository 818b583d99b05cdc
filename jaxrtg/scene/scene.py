"""A renderable scene: one triangle soup with per-face materials, lights and a default camera.

Keeping the whole scene as one (V, 3) / (F, 3) pair makes every renderer a single batched call:
the rasterizer sees one mesh, shaders look materials up by ``face_material``.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.scene.camera import Camera
from jaxrtg.scene.lights import DirectionalLight, LightArrays, PointLight
from jaxrtg.scene.material import Material


@dataclasses.dataclass(frozen=True)
class Scene:
    """Triangles + materials + lights.

    Attributes:
        vertices: (V, 3) float64 world positions.
        faces: (F, 3) int32 triangles, counter-clockwise seen from the front.
        face_material: (F,) int32 index into ``materials``.
        materials: tuple of :class:`Material`.
        lights: tuple of :class:`PointLight` / :class:`DirectionalLight`.
        uv: optional (V, 2) float64 texture coordinates (OBJ convention, v up).
        normals: optional (V, 3) float64 unit shading normals; face normals are used when absent.
        camera: optional default :class:`Camera` (e.g. the Cornell box's published view).
        name: for messages and file names.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_material: np.ndarray
    materials: tuple
    lights: tuple = ()
    uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    camera: Camera | None = None
    name: str = "scene"

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"scene {self.name!r}: vertices must be (V, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere(~np.isfinite(v))[0, 0])
            raise InputError(f"scene {self.name!r}: vertex {bad} has NaN or inf coordinates")
        if f.ndim != 2 or f.shape[1] != 3:
            raise InputError(f"scene {self.name!r}: faces must be (F, 3) triangles, got {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            bad = int(np.argwhere((f < 0) | (f >= len(v)))[0, 0])
            raise InputError(f"scene {self.name!r}: face {bad} indexes a vertex outside [0, {len(v)})")
        fm = np.asarray(self.face_material, dtype=np.int32).reshape(-1)
        if fm.shape != (len(f),):
            raise InputError(f"scene {self.name!r}: face_material must be ({len(f)},), got {fm.shape}")
        materials = tuple(self.materials)
        if not materials or not all(isinstance(m, Material) for m in materials):
            raise InputError(f"scene {self.name!r}: materials must be a non-empty sequence of Material")
        if fm.size and (fm.min() < 0 or fm.max() >= len(materials)):
            raise InputError(f"scene {self.name!r}: face_material indexes outside [0, {len(materials)})")
        lights = tuple(self.lights)
        for i, light in enumerate(lights):
            if not isinstance(light, (PointLight, DirectionalLight)):
                raise InputError(f"scene {self.name!r}: lights[{i}] is not a PointLight/DirectionalLight")
        for attr, width in (("uv", 2), ("normals", 3)):
            a = getattr(self, attr)
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != (len(v), width) or not np.all(np.isfinite(a)):
                    raise InputError(f"scene {self.name!r}: {attr} must be finite ({len(v)}, {width}), got {a.shape}")
                object.__setattr__(self, attr, a)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f.astype(np.int32))
        object.__setattr__(self, "face_material", fm)
        object.__setattr__(self, "materials", materials)
        object.__setattr__(self, "lights", lights)

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) of the referenced vertices."""
        used = self.vertices[np.unique(self.faces)]
        return used.min(axis=0), used.max(axis=0)

    def replace(self, **changes) -> "Scene":
        """A copy with some fields replaced (``dataclasses.replace``, re-validated)."""
        return dataclasses.replace(self, **changes)

    def material_table(self) -> dict[str, np.ndarray]:
        """Materials as arrays for batched shading: diffuse (M,3), specular (M,3), shininess (M,),
        emission (M,3), texture_id (M,) int32 (-1 when untextured)."""
        tex_ids, count = [], 0
        for m in self.materials:
            tex_ids.append(count if m.texture is not None else -1)
            count += m.texture is not None
        return dict(
            diffuse=np.stack([m.diffuse for m in self.materials]),
            specular=np.stack([m.specular for m in self.materials]),
            shininess=np.asarray([m.shininess for m in self.materials], np.float64),
            emission=np.stack([m.emission for m in self.materials]),
            texture_id=np.asarray(tex_ids, np.int32),
        )

    def textures(self) -> list[np.ndarray]:
        """The bound textures, in ``texture_id`` order."""
        return [m.texture for m in self.materials if m.texture is not None]


class UnlitSceneWarning(UserWarning):
    """A scene would render black: no light a renderer uses and no emissive material."""


def warn_if_unlit(scene: Scene, lights=None, *, kinds=(PointLight, DirectionalLight),
                  emission: bool = True, renderer: str = "the renderer") -> bool:
    """Warn (:class:`UnlitSceneWarning`) when ``scene`` would render black, and say whether it is lit.

    Args:
        scene: a :class:`Scene`.
        lights: the lights the renderer was given (a sequence, a ``LightArrays``, or ``None`` for
            ``scene.lights``).
        kinds: the light types ``renderer`` uses (instant radiosity uses point lights only).
        emission: whether ``renderer`` shows emissive materials (then they count as light).
        renderer: the renderer's name, for the message.

    Returns:
        True when some light of ``kinds`` (or, with ``emission``, an emissive material) exists.
    """
    lights = scene.lights if lights is None else lights
    if isinstance(lights, LightArrays):
        d = np.asarray(lights.directional, bool)
        lit = bool((PointLight in kinds and np.any(~d)) or (DirectionalLight in kinds and np.any(d)))
    else:
        lit = any(isinstance(x, kinds) for x in lights)
    if not lit and emission:
        lit = any(np.any(np.asarray(m.emission) > 0) for m in scene.materials)
    if not lit:
        names = "/".join(k.__name__ for k in kinds)
        warnings.warn(f"scene {scene.name!r} has no {names} and no emission: {renderer} renders "
                      "it black", UnlitSceneWarning, stacklevel=3)
    return lit
