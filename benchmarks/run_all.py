"""Run every benchmark script in turn (``make bench``)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = ["raster.py", "subdiv.py", "lod.py", "aa.py"]

if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    for name in sys.argv[1:] or SCRIPTS:
        path = HERE / name
        if not path.exists():
            print(f"[run_all] {name}: not present, nothing to run")
            continue
        print(f"[run_all] {name}")
        runpy.run_path(str(path), run_name="__main__")
