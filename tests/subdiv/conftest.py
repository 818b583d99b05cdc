"""The subdiv room's ``slow`` tests (the exhaustive sweeps) are deselected unless
``JAXRTG_SLOW=full``; their bounded forms are separate, unmarked tests that always run. (The
same rule is coming to ``tests/conftest.py`` for every room; this hook then finds nothing left
to deselect.)"""

from __future__ import annotations

import os
from pathlib import Path

HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    if os.environ.get("JAXRTG_SLOW") == "full":
        return
    keep, drop = [], []
    for item in items:
        mine = HERE in Path(str(item.fspath)).resolve().parents
        (drop if mine and item.get_closest_marker("slow") else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
