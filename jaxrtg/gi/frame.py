"""What every GI frame shares, instant radiosity (:mod:`jaxrtg.gi.renderer`) and PBGI
(:mod:`jaxrtg.gi.pbgi`) alike: the result type, the per-stage timer and the G-buffer's samples
as receivers."""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from jaxrtg.gi.materials import albedo_at

__all__ = ["GIResult", "timed", "sample_receivers"]


@dataclasses.dataclass(frozen=True)
class GIResult:
    """One frame: ``direct``, ``indirect``, ``image = direct + indirect``, each (H, W, 3)
    float32 NumPy linear radiance (box filter over the G-buffer's samples), and ``stats``:
    ``ms`` (milliseconds per stage, see the module docstring), ``vpls``, ``receivers``,
    ``surfels``, ``clamp``, and for ISMs ``cut_pairs``, ``points_per_map`` (mean),
    ``footprints``, ``empty_before``, ``empty_after``, ``overflow``, ``cut_update`` (whether
    the cut came from ``lod.update``)."""

    direct: np.ndarray
    indirect: np.ndarray
    image: np.ndarray
    stats: dict



def timed(ms: dict, name: str, fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` run to completion, its milliseconds added to ``ms[name]`` (and
    ``ms["_progress"](name)`` called first where set)."""
    if "_progress" in ms:
        ms["_progress"](name)
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args, **kwargs))
    ms[name] = ms.get(name, 0.0) + (time.perf_counter() - t0) * 1e3
    return out


@jax.jit
def sample_receivers(g, table):
    """G-buffer ``g``'s samples as receivers: positions, normals, albedo (from the material
    ``table``), each (H W S, 3)."""
    rho = albedo_at(table, g.material_id, g.uv)
    flat = lambda a: a.reshape(-1, a.shape[-1])  # noqa: E731
    return flat(g.position), flat(g.normal), flat(rho)
