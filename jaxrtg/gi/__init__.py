"""jaxrtg.gi (being built)."""

__all__: list[str] = []
