"""jaxrtg.raster (being built)."""

__all__: list[str] = []
