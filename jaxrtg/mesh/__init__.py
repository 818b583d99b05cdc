"""jaxrtg.mesh (being built)."""

__all__: list[str] = []
