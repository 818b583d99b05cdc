"""Many point lights for a scene: the shading-cost knob of the benchmarks and the demo."""

from __future__ import annotations

import math

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.scene.lights import PointLight


def light_grid(scene, n: int, *, height: float = 0.8, spread: float = 0.8, total_intensity: float | None = None,
               color=(1.0, 0.9, 0.75)) -> list:
    """``n`` point lights on a ceil(sqrt(n))² grid in a horizontal plane (y up) over the scene.

    Args:
        scene: a ``jaxrtg.scene.Scene`` (its bounding box places the grid).
        n: number of lights (>= 1).
        height: plane height as a fraction of the box's y extent from its bottom (0.8: under the
            Cornell box's ceiling; > 1 puts the lights above an object).
        spread: fraction of the box's x and z extent the grid covers, centred.
        total_intensity: sum of the lights' intensities (default: the scene's own lights' sum,
            else the box diagonal squared), split evenly, so images stay comparable across n.
        color: RGB of every light.

    Example:
        >>> from jaxrtg.scene import cornell_box
        >>> lights = light_grid(cornell_box(), 64)
        >>> len(lights), round(sum(l.intensity for l in lights))
        (64, 300000)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"light_grid: n must be an integer >= 1, got {n!r}")
    lo, hi = scene.bounds()
    ext = hi - lo
    if total_intensity is None:
        own = sum(light.intensity for light in scene.lights if isinstance(light, PointLight))
        total_intensity = own if own > 0 else float(np.dot(ext, ext))
    k = math.ceil(math.sqrt(n))
    centre = (lo + hi) / 2
    t = np.linspace(-0.5, 0.5, k) * spread if k > 1 else np.zeros(1)
    y = lo[1] + height * ext[1]
    pts = [(centre[0] + a * ext[0], y, centre[2] + b * ext[2]) for a in t for b in t][:n]
    return [PointLight(p, color=color, intensity=total_intensity / n) for p in pts]
