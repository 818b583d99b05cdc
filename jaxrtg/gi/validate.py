"""Eager checks of a GI request: the scene, the camera and the options, before any work."""

from __future__ import annotations

import math

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.scene.camera import Camera
from jaxrtg.scene.lights import PointLight
from jaxrtg.scene.scene import Scene

__all__ = ["check_scene", "check_camera", "check_count", "check_power_of_two"]


def check_count(value, name: str) -> int:
    """``value`` as an int >= 1, else :class:`InputError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def check_power_of_two(value, name: str) -> int:
    v = check_count(value, name)
    if v < 2 or v & (v - 1):
        raise InputError(f"{name} must be a power of two >= 2, got {value!r}")
    return v


def check_scene(scene) -> Scene:
    """GI needs a :class:`Scene` of diffuse materials lit by point lights: no lights,
    directional lights, non-finite light positions, emissive materials (area lights: part 1
    has point lights only; use ``cornell_box(lamp=False)``) and albedo above 1 raise
    :class:`InputError` naming the light or material. Specular terms are ignored."""
    if not isinstance(scene, Scene):
        raise InputError(f"GI needs a jaxrtg.scene.Scene, got {type(scene).__name__}")
    if not scene.lights:
        raise InputError(f"scene {scene.name!r} has no lights: GI needs at least one PointLight")
    for i, light in enumerate(scene.lights):
        if not isinstance(light, PointLight):
            raise InputError(f"scene {scene.name!r}: lights[{i}] is a {type(light).__name__}; "
                             "GI supports PointLight only")
        if not np.all(np.isfinite(np.asarray(light.position, np.float64))):
            raise InputError(f"scene {scene.name!r}: lights[{i}] has a non-finite position "
                             f"{np.asarray(light.position).tolist()}")
    for m, mat in enumerate(scene.materials):
        if np.any(np.asarray(mat.emission) > 0):
            raise InputError(f"scene {scene.name!r}: material {m} ({mat.name!r}) is emissive; GI "
                             "is lit by point lights only (drop the emitter, e.g. "
                             "cornell_box(lamp=False))")
        if np.any(np.asarray(mat.diffuse) > 1):
            raise InputError(f"scene {scene.name!r}: material {m} ({mat.name!r}) has diffuse "
                             f"albedo {np.asarray(mat.diffuse).tolist()} > 1 (not energy "
                             "conserving)")
        if mat.texture is not None and float(np.max(mat.texture)) > 1:
            raise InputError(f"scene {scene.name!r}: material {m} ({mat.name!r}) has texels > 1 "
                             "(albedo must stay <= 1)")
    return scene


def _first_hits(v, f, origin, dirs):
    """(face (R,), t (R,)) of rays from one origin, brute force (Moller-Trumbore)."""
    best_t = np.full(len(dirs), np.inf)
    best_f = np.full(len(dirs), -1)
    for s in range(0, len(f), 4096):
        tri = v[f[s:s + 4096]]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        pv = np.cross(dirs[:, None], e2[None])
        det = np.sum(e1[None] * pv, axis=-1)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = origin - tri[:, 0]
        u = np.sum(tv[None] * pv, axis=-1) * inv
        qv = np.cross(tv, e1)
        w = np.sum(dirs[:, None] * qv[None], axis=-1) * inv
        t = np.sum(e2 * qv, axis=-1)[None] * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
        t = np.where(hit, t, np.inf)
        k = np.argmin(t, axis=1)
        tk = t[np.arange(len(dirs)), k]
        better = tk < best_t
        best_t = np.where(better, tk, best_t)
        best_f = np.where(better, k + s, best_f)
    return best_f, best_t


def check_camera(scene: Scene, camera) -> Camera:
    """``camera`` (default ``scene.camera``) as a single :class:`Camera`; a camera inside
    geometry (most of a 5 x 5 grid of its rays hit the back of a face first) raises
    :class:`InputError`."""
    camera = scene.camera if camera is None else camera
    if camera is None:
        raise InputError(f"scene {scene.name!r} has no default camera; pass camera=")
    if not isinstance(camera, Camera) or np.ndim(camera.eye) != 1:
        raise InputError("GI renders one jaxrtg.scene.Camera at a time")
    eye = np.asarray(camera.eye, np.float64)
    if not np.all(np.isfinite(eye)):
        raise InputError(f"camera eye must be finite, got {eye.tolist()}")
    g = (np.arange(5) + 0.5) / 5
    x, y = np.meshgrid(g * camera.width, g * camera.height)
    tan = float(camera.tan_half_fov)
    xn = (x.ravel() / camera.width * 2 - 1) * tan * camera.aspect
    yn = (1 - y.ravel() / camera.height * 2) * tan
    right, up, fwd = (np.asarray(a, np.float64) for a in (camera.right, camera.up, camera.forward))
    dirs = xn[:, None] * right + yn[:, None] * up + fwd
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    face, _ = _first_hits(scene.vertices, scene.faces, eye, dirs)
    hit = face >= 0
    if hit.any():
        tri = scene.vertices[scene.faces[face[hit]]]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        back = np.sum(n * dirs[hit], axis=1) > 0
        if back.sum() > 0.5 * len(dirs):
            raise InputError(f"camera at {eye.tolist()} is inside geometry: {int(back.sum())} of "
                             f"{len(dirs)} test rays hit the back of a face first (e.g. face "
                             f"{int(face[hit][back][0])})")
    return camera


def check_clamp(clamp) -> float:
    if not (isinstance(clamp, (int, float, np.floating)) and not isinstance(clamp, bool)
            and math.isfinite(clamp) and clamp >= 0):
        raise InputError(f"clamp must be a finite distance >= 0, got {clamp!r}")
    return float(clamp)
