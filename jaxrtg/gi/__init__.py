"""jaxrtg.gi: global illumination from ManyLoDs cuts (part 1: instant radiosity with imperfect
shadow maps). Imports the core rooms and ``lod``; nothing imports it but commands, demos and
benchmarks. See docs/gi.md.

- :func:`surfels` / :func:`surfel_tree`: stratified surfels with albedo, their ManyLoDs tree.
- :func:`shadow_maps` / :func:`cube_visibility`: cube shadow maps of point lights (one
  rasterizer call for all faces); :func:`direct_radiance`.
- :func:`reflective_shadow_maps` / :func:`sample_vpls`: cube RSMs and VPLs from them.
- :func:`ism` / :func:`pull_push`: imperfect shadow maps from cuts or uniform points.
- :func:`gather`: the instant-radiosity gather (ISM, exact or no visibility, sharded over VPLs).
- :func:`render`, :class:`Renderer`: whole frames, static or dynamic (``lod.refit`` +
  ``lod.update``), :class:`GIResult`.
- :class:`RayCaster`: exact visibility with Embree (``embreex``, optional).
"""

from jaxrtg.gi.compare import agreement, block_rms, image_stats
from jaxrtg.gi.cubemap import CubeShadowMaps, cube_visibility, shadow_maps, texel_solid_angles
from jaxrtg.gi.direct import direct_radiance
from jaxrtg.gi.exact import RayCaster
from jaxrtg.gi.gather import (ISM_BIAS, default_clamp, exact_visibility, gather,
                              ism_pair_visibility, pair_mask)
from jaxrtg.gi.interleave import geometry_blur
from jaxrtg.gi.ism import ISM, MAX_FOOTPRINT, POINT_SETS, hemisphere_views, ism, pull_push
from jaxrtg.gi.renderer import VISIBILITY, FrameState, GIResult, Renderer, render
from jaxrtg.gi.rsm import RSM, VPLs, reflective_shadow_maps, sample_vpls
from jaxrtg.gi.scenes import GI_LIGHT_POSITION, gi_cornell_box
from jaxrtg.gi.surfels import Surfels, face_allocation, surfel_tree, surfels

__all__ = [
    "Surfels", "surfels", "surfel_tree", "face_allocation",
    "CubeShadowMaps", "shadow_maps", "cube_visibility", "texel_solid_angles", "direct_radiance",
    "RSM", "VPLs", "reflective_shadow_maps", "sample_vpls",
    "ISM", "ism", "pull_push", "hemisphere_views", "MAX_FOOTPRINT", "POINT_SETS",
    "gather", "default_clamp", "pair_mask", "ism_pair_visibility", "exact_visibility", "ISM_BIAS",
    "geometry_blur",
    "GIResult", "FrameState", "Renderer", "render", "VISIBILITY",
    "RayCaster", "GI_LIGHT_POSITION", "gi_cornell_box",
    "agreement", "block_rms", "image_stats",
]
