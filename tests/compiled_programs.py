"""Test-module teardown for rooms whose compiled programs are worth keeping across modules.

tests/conftest.py drops every compiled program after each module (an xdist worker's share of the
lod modules would otherwise reach the process's cap on memory mappings, vm.max_map_count, and
crash in XLA:CPU's next compile). The aa and raster rooms compile fewer, smaller programs and use
the same shapes across their modules (the tiny Cornell view, the synthetic G-buffers, the padded
32x24 raster inputs), so their conftests override that fixture with this one: programs stay
while the process holds less than half of the cap, and are dropped as before beyond it.
"""

from __future__ import annotations

import jax

from jaxrtg.compile_room import map_count, map_limit

FRACTION = 0.5


def clear_when_crowded() -> bool:
    """Drop JAX's compiled programs if the process holds more than FRACTION of its mapping cap."""
    limit = map_limit()
    if limit is None or map_count() > FRACTION * limit:
        jax.clear_caches()
        return True
    return False
