"""jaxrtg.image (being built)."""

__all__: list[str] = []
