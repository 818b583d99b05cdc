"""jaxrtg.raster: the one scatter-min rasterizer (core room: imports no technique).

- :func:`rasterize` triangles -> :class:`GBuffer` (per-sample triangle id, depth, barycentrics),
  top-left fill rule, exact near-plane clipping, optional back-face culling, vmap over cameras.
- :func:`interpolate`, :func:`attribute_derivatives`: per-sample attributes and their exact
  screen-space derivatives.
- :func:`gbuffer`: the deferred :class:`SceneGBuffer` of a :class:`~jaxrtg.scene.Scene`.
- :func:`splat_points`: points -> many small depth maps (imperfect shadow maps).
- :func:`plan_raster` / :func:`rasterize_planned`: the host plan and the traceable kernel.

Conventions are in docs/raster.md.
"""

from jaxrtg.raster.scene_gbuffer import SceneGBuffer, gbuffer
from jaxrtg.raster.attributes import attribute_derivatives, interpolate
from jaxrtg.raster.patterns import MAX_SPP, PATTERNS, sample_offsets
from jaxrtg.raster.plan import RasterPlan, pad_mesh, plan_raster
from jaxrtg.raster.kernel import GBuffer, rasterize_planned
from jaxrtg.raster.driver import rasterize
from jaxrtg.raster.splat import splat_points

__all__ = [
    "rasterize",
    "GBuffer",
    "interpolate",
    "attribute_derivatives",
    "gbuffer",
    "SceneGBuffer",
    "splat_points",
    "sample_offsets",
    "PATTERNS",
    "MAX_SPP",
    "plan_raster",
    "rasterize_planned",
    "RasterPlan",
    "pad_mesh",
]
