"""Loading OBJ + MTL scenes into a :class:`Scene`.

The OBJ is read by the project's one scanner (:func:`jaxrtg.mesh.obj.scan_obj`, not trimesh) so that materials and per-corner attributes are
kept exactly: every distinct (position, uv, normal) corner triple becomes one scene vertex, and
polygons are split into triangle fans. MTL fields read: ``Kd`` (diffuse), ``Ks`` (specular),
``Ns`` (shininess), ``Ke`` (emission), ``map_Kd`` (diffuse texture, PNG/EXR, decoded from sRGB to
linear for 8-bit files). Emissive faces become point lights (see :func:`lights_from_emitters`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.obj import check_forward_references, scan_obj
from jaxrtg.scene.camera import Camera
from jaxrtg.scene.lights import PointLight
from jaxrtg.scene.material import Material
from jaxrtg.scene.scene import Scene


def from_srgb(encoded) -> np.ndarray:
    """sRGB-encoded [0, 1] -> linear [0, 1] (inverse of :func:`jaxrtg.image.to_srgb`)."""
    x = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def read_texture(path) -> np.ndarray:
    """The texture file ``path`` as (H, W, 3) float32 *linear* values (8-bit files are
    sRGB-decoded)."""
    from jaxrtg.image import read

    path = Path(path)
    tex = read(path)
    if tex.shape[2] >= 3:
        tex = tex[..., :3]
    else:
        tex = np.repeat(tex[..., :1], 3, axis=2)
    return tex if path.suffix.lower() in (".exr", ".hdr") else from_srgb(tex)


def _parse_mtl(path: Path) -> dict[str, Material]:
    materials: dict[str, dict] = {}
    current = None
    for lineno, raw in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, *rest = line.split()
        if key == "newmtl":
            current = " ".join(rest)
            materials[current] = {"name": current}
            continue
        if current is None:
            continue
        try:
            if key in ("Kd", "Ks", "Ke"):
                vals = [float(v) for v in rest[:3]]
                materials[current][key] = vals * 3 if len(vals) == 1 else vals
            elif key == "Ns":
                materials[current]["Ns"] = float(rest[0])
            elif key == "map_Kd":
                materials[current]["map_Kd"] = path.parent / rest[-1]
        except (ValueError, IndexError) as e:
            raise InputError(f"{path}:{lineno}: cannot parse {line!r}") from e
    out = {}
    for name, m in materials.items():
        texture = read_texture(m["map_Kd"]) if "map_Kd" in m else None
        out[name] = Material(diffuse=m.get("Kd", (0.7, 0.7, 0.7)), specular=m.get("Ks", (0, 0, 0)),
                             shininess=m.get("Ns", 1.0), emission=m.get("Ke", (0, 0, 0)),
                             texture=texture, name=name)
    return out


def lights_from_emitters(vertices, faces, face_material, materials) -> tuple[PointLight, ...]:
    """One point light per emissive material, at the area-weighted centroid of its faces pushed
    1e-3 of the scene size along their mean normal, with radiant intensity ``Le · A`` (a
    Lambertian emitter of radiance Le and area A has intensity Le·A·cosθ).

    Args:
        vertices, faces: (V, 3) float and (F, 3) int triangles.
        face_material: (F,) int index into ``materials`` (a sequence of :class:`Material`).

    Returns:
        tuple of :class:`PointLight`, one per material with emission and faces of area > 0.
    """
    lights = []
    v = np.asarray(vertices, np.float64)
    tri = v[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    size = float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 1.0
    for mid, mat in enumerate(materials):
        sel = face_material == mid
        if not np.any(mat.emission > 0) or not np.any(sel) or area[sel].sum() == 0:
            continue
        a = area[sel].sum()
        centre = (tri[sel].mean(axis=1) * area[sel, None]).sum(0) / a
        normal = cross[sel].sum(0)
        normal = normal / max(np.linalg.norm(normal), 1e-30)
        le = mat.emission
        peak = float(le.max())
        lights.append(PointLight(position=centre + 1e-3 * size * normal, color=le / peak, intensity=peak * a))
    return tuple(lights)


def default_camera(vertices, *, width: int = 256, height: int = 256, fov_y_deg: float = 40.0) -> Camera:
    """A camera on the +z side of the bounding box of ``vertices`` ((V, 3) float) looking at its
    centre, framing it whole with a ``fov_y_deg`` vertical field of view, ``width`` × ``height``
    pixels."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v.min(0), v.max(0)
    centre, radius = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    dist = radius / np.sin(np.radians(fov_y_deg) / 2) * 1.05
    eye = centre + np.array([0.35, 0.25, 1.0]) / np.linalg.norm([0.35, 0.25, 1.0]) * dist
    return Camera.look_at(eye, centre, [0, 1, 0], fov_y_deg, width, height,
                          near=dist * 1e-3, far=dist * 4)


def load(path, *, texture=None, width: int = 256, height: int = 256) -> Scene:
    """Load an OBJ scene (with its MTL materials when it names one).

    Args:
        path: the .obj file.
        texture: optional texture file (PNG/EXR) bound as the diffuse texture of every material
            without one — for textured meshes that ship no MTL (e.g. Spot). A scene without any
            material gets one white material.
        width, height: image size of the default camera (framing the bounding box).

    Returns:
        A :class:`Scene` with lights from emissive materials (none if nothing emits).

    Example:
        >>> scene = load("../shared/data/scenes/textured/spot/spot_triangulated.obj",
        ...              texture="../shared/data/scenes/textured/spot/spot_texture.png")  # doctest: +SKIP
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"scene file not found: {path}")
    if path.suffix.lower() != ".obj":
        raise InputError(f"scene files are OBJ (+MTL); got {path.name}")
    rec = scan_obj(path)
    materials: dict[str, Material] = {}
    for lib in rec.mtllibs:
        mtl = path.parent / lib
        if not mtl.exists():
            raise InputError(f"{path.name}: material library {lib} not found beside it")
        materials.update(_parse_mtl(mtl))
    check_forward_references(path, rec)
    # every distinct (position, uv, normal) corner becomes one scene vertex; polygons -> fans
    key_of: dict[tuple[int, int, int], int] = {}
    tri_corners: list[tuple[int, int, int]] = []
    tri_mat: list[str] = []
    for face, mat in zip(rec.faces, rec.face_material):
        ids = [key_of.setdefault(c, len(key_of)) for c in face]
        tri_corners += [(ids[0], ids[k], ids[k + 1]) for k in range(1, len(ids) - 1)]
        tri_mat += [mat] * (len(ids) - 2)
    pos, uvs, nrm = rec.positions, rec.uvs, rec.normals
    corner = np.asarray(list(key_of), dtype=np.int64)  # dicts keep insertion order = vertex order
    vertices = np.asarray(pos, np.float64)[corner[:, 0]]
    has_uv = bool(np.all(corner[:, 1] >= 0))
    has_n = bool(np.all(corner[:, 2] >= 0))
    uv = np.asarray(uvs, np.float64)[corner[:, 1]] if has_uv else None
    normals = None
    if has_n:
        normals = np.asarray(nrm, np.float64)[corner[:, 2]]
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    bound = read_texture(texture) if texture is not None else None
    names = sorted(set(tri_mat))
    mats = []
    for name in names:
        m = materials.get(name, Material(diffuse=(0.8, 0.8, 0.8), name=name or "default"))
        if bound is not None and m.texture is None:
            m = Material(diffuse=(1.0, 1.0, 1.0) if name not in materials else m.diffuse,
                         specular=m.specular, shininess=m.shininess, emission=m.emission,
                         texture=bound, name=m.name)
        mats.append(m)
    faces = np.asarray(tri_corners, np.int32)
    face_material = np.asarray([names.index(n) for n in tri_mat], np.int32)
    lights = lights_from_emitters(vertices, faces, face_material, mats)
    camera = default_camera(vertices, width=width, height=height)
    return Scene(vertices=vertices, faces=faces, face_material=face_material, materials=tuple(mats),
                 lights=lights, uv=uv, normals=normals, camera=camera, name=path.stem)
