"""jaxrtg.aa (being built)."""

from jaxrtg.aa.shade import Surface, material_lookup, shade
from jaxrtg.aa.texture import MipMap, build_mipmap, represented_footprint, sample, widen_footprint

__all__: list[str] = []
__all__ += ["MipMap", "build_mipmap", "sample", "widen_footprint", "represented_footprint"]
__all__ += ["shade", "material_lookup", "Surface"]
