"""``render``: one API for SSAA, single sample, MSAA-style, FXAA and adaptive supersampling.

Stages (each timed on its own in ``stats.timings``, seconds, results blocked on):

1. ``raster``: ``jaxrtg.raster.gbuffer`` with ``spp`` samples (1 for ``single``/``fxaa``);
2. ``classify``: per-pixel clusters (:func:`jaxrtg.aa.classify`; ``msaa`` clusters by primitive only);
3. ``schedule``: compaction of one representative per cluster (:func:`jaxrtg.aa.schedule`);
4. ``shade``: one batched shading call (every sample for ``ssaa``/``single``; the list's used
   slots, rounded up to an eighth of its capacity, for ``adaptive``/``msaa``);
5. ``resolve``: scatter back and box filter; ``post``: FXAA.

Stages a method does not run are absent from ``timings``. The first call of a shape includes
JIT compilation; benchmarks call twice and report the second.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.clustering import classify, resolve_thresholds
from jaxrtg.aa.deferred import light_arrays, resolve, resolve_samples, shade_every_sample, shade_list
from jaxrtg.aa.postfx import fxaa
from jaxrtg.aa.shadelist import schedule, shaded_per_pixel
from jaxrtg.aa.shading import MODELS
from jaxrtg.aa.tables import scene_tables
from jaxrtg.aa.validate import as_arrays, check_gbuffer
from jaxrtg.errors import InputError
from jaxrtg.scene.lights import LightArrays, pack_lights
from jaxrtg.scene.scene import warn_if_unlit

METHODS = ("ssaa", "single", "msaa", "fxaa", "adaptive")


@dataclasses.dataclass
class RenderStats:
    """What a render cost.

    Attributes:
        method, spp: as asked (``spp`` is the nominal count the fractions refer to).
        shaded_samples: samples that went through the shader.
        total_samples: ``H * W * spp``.
        shaded_fraction: ``shaded_samples / total_samples``.
        shaded_per_pixel: (H, W) int32 heat map of shaded samples per pixel.
        cluster_histogram: (spp + 1,) pixels with k clusters (k = 0 .. spp); for ``ssaa`` every
            covered pixel counts spp, for ``single``/``fxaa`` one.
        timings: seconds per stage (see the module docstring).
        capacity, overflow, compactions: of the shade list (adaptive, msaa).
    """

    method: str
    spp: int
    shaded_samples: int
    total_samples: int
    shaded_fraction: float
    shaded_per_pixel: np.ndarray
    cluster_histogram: np.ndarray
    timings: dict
    capacity: int | None = None
    overflow: bool = False
    compactions: int = 0

    @property
    def shaded_per_pixel_mean(self) -> float:
        return self.shaded_samples / max(1, self.shaded_per_pixel.size)


def _lights(scene, lights) -> LightArrays:
    if lights is None:
        lights = scene.lights
    if isinstance(lights, LightArrays):
        return lights
    return pack_lights(lights)


def _timed(timings, name, fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0
    return out


def _shade_used(ga, plan, lst, tables, light, eye, *, model):
    """(capacity, 3) colours of the list: :func:`shade_list` on its used slots only, rounded up to
    an eighth of the capacity (at most 8 shapes per capacity), zeros after them as in the unused
    slots of a full call. The list's capacity is at least one slot per pixel (the overflow
    fallback needs it); on a mostly empty frame far fewer slots are in use."""
    cap = lst.capacity
    step = max(256, cap // 8)
    width = min(cap, step * max(1, -(-min(int(lst.count), cap) // step)))
    if width == cap:
        return shade_list(ga, plan, lst, tables, light, eye, model=model)
    head = dataclasses.replace(lst, sample=lst.sample[:width], cluster=lst.cluster[:width], valid=lst.valid[:width])
    colors = shade_list(ga, plan, head, tables, light, eye, model=model)
    return jnp.concatenate([colors, jnp.zeros((cap - width, 3), colors.dtype)])


def _gbuffer(scene, camera, spp, pattern):
    from jaxrtg.raster import gbuffer

    return gbuffer(scene, camera, spp=spp, pattern=pattern)


def render(scene, camera=None, lights=None, *, spp: int = 16, method: str = "adaptive",
           pattern: str = "rotated", model: str = "blinn_phong", texture_mode: str = "aniso",
           specular: bool = True, texture: bool = True, capacity: int | None = None,
           capacity_multiplier: float = 1.25, strict: bool = True, retry: bool = True,
           background=(0.0, 0.0, 0.0), g=None, progress=None, **thresholds):
    """Render a scene with one anti-aliasing method.

    Args:
        scene: a ``jaxrtg.scene.Scene``.
        camera: a ``jaxrtg.scene.Camera`` (default: ``scene.camera``).
        lights: PointLight/DirectionalLight sequence or LightArrays (default ``scene.lights``);
            the number of lights is the shading-cost knob.
        spp: samples per pixel of the supersampled G-buffer (``ssaa``, ``msaa``, ``adaptive``).
        method: ``"ssaa"`` (shade every sample), ``"single"`` (one centre sample per pixel),
            ``"msaa"`` (one shade per primitive per pixel), ``"fxaa"`` (FXAA on ``single``),
            ``"adaptive"`` (cluster analysis, see :func:`jaxrtg.aa.classify`).
        pattern: sample pattern of the G-buffer (``"rotated"``, ``"grid"``, ``"halton"``).
        model: ``"blinn_phong"`` or ``"ggx"``.
        texture_mode: texture filter (``"aniso"``, ``"trilinear"``, ...).
        specular, texture: the classifier's shading-aware terms (adaptive only).
        capacity, capacity_multiplier, strict, retry: shade list capacity and overflow contract
            (see :func:`jaxrtg.aa.schedule`).
        background: RGB of samples that hit nothing.
        g: a precomputed G-buffer to use instead of rasterizing (its spp wins).
        progress: optional callable, called with each stage's name (``"raster"``, ``"classify"``,
            ``"schedule"``, ``"shade"``, ``"resolve"``, ``"post"``) as the stage starts: the first
            call of a shape compiles every stage, several seconds in all at 640x480
            (``benchmarks/aa_first_call.py``), which a caller can report as it goes.
        **thresholds: ``depth_tol``, ``normal_tol_deg``, ``specular_tol``, ``texture_tol``,
            ``light_tol`` (defaults in ``jaxrtg.aa.DEFAULTS``; ``math.inf`` turns a term off).

    Returns:
        (image (H, W, 3) float32 linear radiance as a NumPy array, :class:`RenderStats`).

    Raises:
        InputError: unknown method/model, bad thresholds, spp the pattern cannot make, bad G-buffer.

    Example:
        >>> from jaxrtg.scene import cornell_box
        >>> img, stats = render(cornell_box(width=32, height=32), spp=4)   # doctest: +SKIP
        >>> img.shape, stats.shaded_fraction < 1                           # doctest: +SKIP
        ((32, 32, 3), True)
    """
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {METHODS}")
    if model not in MODELS:
        raise InputError(f"unknown shading model {model!r}; choose one of {MODELS}")
    th = resolve_thresholds(**thresholds)
    camera = camera if camera is not None else scene.camera
    if camera is None:
        raise InputError(f"scene {scene.name!r} has no camera; pass one")
    packed = _lights(scene, lights)
    warn_if_unlit(scene, packed, renderer="aa.render")
    light = light_arrays(packed)
    bg = jnp.asarray(np.broadcast_to(np.asarray(background, np.float32), (3,)))
    eye = jnp.asarray(camera.eye, jnp.float32)
    tables = scene_tables(scene, mode=texture_mode)
    timings: dict = {}

    def timed(name, fn, *args, **kwargs):
        if progress is not None:
            progress(name)
        return _timed(timings, name, fn, *args, **kwargs)

    one = method in ("single", "fxaa")
    given = g is not None
    if not given:
        g = timed("raster", _gbuffer, scene, camera, 1 if one else spp, "grid" if one else pattern)
    h, w, s = check_gbuffer(g, values=False)
    ga = as_arrays(g)
    nominal = s if given else spp
    total = h * w * nominal

    if method in ("ssaa", "single", "fxaa"):
        colors = timed("shade", shade_every_sample, ga, tables, light, eye, model=model)
        img = timed("resolve", resolve_samples, colors, ga.tri_id, background=bg)
        if method == "fxaa":
            img = timed("post", fxaa, img)
        per_pixel = np.full((h, w), s, np.int32)
        hist = np.bincount(np.full(h * w, s), minlength=nominal + 1)
        stats = RenderStats(method, nominal, h * w * s, total, h * w * s / total, per_pixel, hist, timings)
        return np.asarray(img, np.float32), stats

    if method == "msaa":
        plan = timed("classify", classify, g, materials=scene, depth_tol=math.inf,
                     normal_tol_deg=math.inf, specular=False, texture=False, validate=False)
    else:
        plan = timed("classify", classify, g, materials=scene, specular=specular, texture=texture,
                     textures=tables, lights=packed, validate=False, **th)
    lst, tries = timed("schedule", schedule, plan, capacity=capacity,
                       capacity_multiplier=capacity_multiplier, strict=strict, retry=retry)
    colors = timed("shade", _shade_used, ga, plan, lst, tables, light, eye, model=model)
    img = timed("resolve", resolve, plan, lst, colors, background=bg)
    per_pixel = shaded_per_pixel(plan)
    shaded = int(min(int(lst.count), lst.capacity))
    stats = RenderStats(method, nominal, shaded, total, shaded / total, per_pixel, plan.histogram(),
                        timings, capacity=lst.capacity, overflow=bool(lst.overflow), compactions=tries)
    return np.asarray(img, np.float32), stats



