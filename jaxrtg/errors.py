"""The one exception type users catch for bad input."""

from __future__ import annotations


class InputError(ValueError):
    """Input that jaxrtg refuses, raised eagerly before any work starts.

    The message names the offending element (a face index, a vertex, a field name, a size), so
    that the caller can find it without a debugger.

    Example:
        >>> import jaxrtg
        >>> try:
        ...     jaxrtg.subdiv.plan([[0, 1, 2, 3]], level=1, scheme="loop")
        ... except jaxrtg.InputError as e:
        ...     print(type(e).__name__)
        InputError
    """


class CapacityError(RuntimeError):
    """A fixed-capacity buffer overflowed and the caller asked for no retry.

    Raised only by entry points called with ``strict=True`` and ``retry=False``; by default the
    host side retries with a larger capacity, and ``strict=False`` returns a valid coarser result
    flagged with ``overflow=True``.
    """
