"""jaxrtg.aa (being built)."""

__all__: list[str] = []
