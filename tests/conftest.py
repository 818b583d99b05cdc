"""Shared test set-up: hypothesis profiles, x64 for reference comparisons, the shared data path.

- Hypothesis profile ``ci`` (derandomized, ``deadline=None``, bounded examples) is selected when
  ``CI=true``; ``dev`` (random, more examples) otherwise. ``HYPOTHESIS_PROFILE`` overrides both.
- ``x64``: a fixture that turns on ``jax_enable_x64`` for the duration of one test.
- ``shared_data``: the ``../shared/data`` folder beside the repository; a test that needs it fails
  with a clear message when it is missing (it never skips).
- Tests marked ``slow`` (exhaustive sweeps; each has a bounded, unmarked form) are deselected
  unless ``JAXRTG_SLOW=full``; pytest reports them as deselected.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import pytest
from hypothesis import HealthCheck, settings

from jaxrtg.compile_room import map_count, map_limit

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = (REPO / ".." / "shared" / "data").resolve()

# Compile once per machine: the persistent cache cuts repeated XLA compiles across local test
# runs. One directory per xdist worker: without eviction JAX writes entries without a lock, so a
# worker could read another's half-written executable. Not under CI=true: CI starts from a fresh
# clone (a cold cache), and twice in -n 2 runs here a worker crashed (SIGSEGV) inside the cache
# code, once reading an entry, once writing one (jax 0.10.2, not reproducible alone).
if not os.environ.get("CI"):
    _WORKER = os.environ.get("PYTEST_XDIST_WORKER", "main")
    jax.config.update("jax_compilation_cache_dir", str(REPO / ".jax_cache" / _WORKER))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=12, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "dev", deadline=None, max_examples=40, print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))


def pytest_collection_modifyitems(config, items):
    if os.environ.get("JAXRTG_SLOW") == "full":
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


def shared_path(*parts: str) -> Path:
    """Path inside ../shared/data; fails loudly (never skips) when the data is missing."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.fail(f"shared test data missing: {path} (tests read ../shared/data beside the repository)")
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return shared_path()


@pytest.fixture
def x64():
    """Enable float64 in JAX for one test (reference comparisons)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def strict_promotion():
    """Strict dtype promotion and rank promotion errors for one test."""
    with jax.numpy_dtype_promotion("strict"), jax.numpy_rank_promotion("raise"):
        yield


def _resident_bytes() -> int:
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


MAP_LIMIT = map_limit()
#: A worker whose resident memory passes this drops its compiled programs too (they hold code
#: and constants; two workers share the CI machine).
MEMORY_LIMIT = 3 << 30


@pytest.fixture(autouse=True)
def _room_for_compiled_code():
    """Compiled programs are dropped when the worker's memory mappings near the cap. XLA:CPU
    maps every compiled kernel on its own (a lod update executable holds ~1900 mappings), and
    a process that reaches vm.max_map_count (65530 by default) aborts in its next compile
    ("LLVM compilation error: Cannot allocate memory"); an xdist worker's share of the suite
    compiles far more than that. Below half the cap, and below :data:`MEMORY_LIMIT` of resident
    memory, the caches stay, so tests of one module and the next share compiled programs
    (reading the mappings costs ~1 ms a test)."""
    yield
    if (MAP_LIMIT and map_count() > MAP_LIMIT // 2) or _resident_bytes() > MEMORY_LIMIT:
        jax.clear_caches()
