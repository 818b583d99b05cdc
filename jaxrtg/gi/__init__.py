"""jaxrtg.gi: global illumination from ManyLoDs cuts (instant radiosity with imperfect shadow
maps). Imports the core rooms and ``lod``; nothing imports it but commands, demos, benchmarks."""

from jaxrtg.gi.exact import RayCaster
from jaxrtg.gi.scenes import GI_LIGHT_POSITION, gi_cornell_box

__all__ = ["RayCaster", "GI_LIGHT_POSITION", "gi_cornell_box"]
