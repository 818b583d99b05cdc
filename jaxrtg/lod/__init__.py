"""jaxrtg.lod (being built)."""

__all__: list[str] = []
