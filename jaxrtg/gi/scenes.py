"""The scenes the GI tests and references use."""

from __future__ import annotations

from jaxrtg.scene.builtin import cornell_box

__all__ = ["GI_LIGHT_POSITION", "gi_cornell_box"]

#: The GI Cornell box's point light (mm): 148.8 mm under the ceiling. The default light, 8.8 mm
#: under it, lights the ceiling near it almost singularly (1/d^2), which makes one-bounce
#: references heavy-tailed (31 % path-traced noise at 4096 spp).
GI_LIGHT_POSITION = (278.0, 400.0, 279.5)


def gi_cornell_box(*, width: int = 64, height: int = 64, light_intensity: float = 3.0e5,
                   floor_texture=None):
    """``cornell_box(light_position=GI_LIGHT_POSITION, lamp=False)``: the Cornell box lit by one
    point light (radiant intensity ``light_intensity`` W/sr, colour (1, 0.9, 0.75)), without the
    emissive lamp quad, seen through the published camera at ``width`` x ``height`` pixels;
    ``floor_texture`` as in ``cornell_box``."""
    return cornell_box(light_position=GI_LIGHT_POSITION, lamp=False, width=width, height=height,
                       light_intensity=light_intensity, floor_texture=floor_texture)
