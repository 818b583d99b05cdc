"""jaxrtg.aa: adaptive supersampling for deferred shading, with anisotropic texture filtering.

Pipeline: ``g = jaxrtg.raster.gbuffer(scene, camera, spp=16)`` -> :func:`classify` (per-pixel
clusters) -> :func:`schedule` (compacted list of representatives, overflow contract) ->
:func:`shade_list` (one batched shading call) -> :func:`resolve` (scatter back, box filter).
:func:`render` runs it end to end for ``"ssaa"``, ``"single"``, ``"msaa"``, ``"fxaa"`` and
``"adaptive"``; :func:`write_gbuffer` / :func:`read_gbuffer` exchange G-buffers as EXR.
"""

from jaxrtg.aa.shading import Surface, material_lookup, shade
from jaxrtg.aa.texture import MipMap, build_mipmap, represented_footprint, sample, widen_footprint

__all__: list[str] = []
__all__ += ["MipMap", "build_mipmap", "sample", "widen_footprint", "represented_footprint"]
__all__ += ["shade", "material_lookup", "Surface"]

from jaxrtg.aa.clustering import DEFAULTS, ClusterPlan, classify
from jaxrtg.aa.deferred import resolve, resolve_samples, shade_every_sample, shade_list
from jaxrtg.aa.postfx import fxaa
from jaxrtg.aa.gbuffer_io import read_gbuffer, write_gbuffer
from jaxrtg.aa.lights import light_grid
from jaxrtg.aa.methods import METHODS, RenderStats, render
from jaxrtg.aa.shadelist import ShadeList, allocate, compact, schedule
from jaxrtg.aa.tables import SceneTables, scene_tables
from jaxrtg.aa.validate import check_gbuffer

__all__ += ["classify", "ClusterPlan", "DEFAULTS", "schedule", "allocate", "compact", "ShadeList",
            "shade_list", "shade_every_sample", "resolve", "resolve_samples", "fxaa",
            "render", "RenderStats", "METHODS", "read_gbuffer", "write_gbuffer", "scene_tables",
            "SceneTables", "check_gbuffer", "light_grid"]
