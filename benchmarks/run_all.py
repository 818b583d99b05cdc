"""Run every benchmark script in turn (``make bench``), then copy the tables into the docs.

Each script runs in a process of its own: some set up JAX before importing it (``lod.py`` asks
for two host devices), and one script's compiled programs and memory do not weigh on the next.
``python benchmarks/run_all.py lod.py aa.py`` runs only those.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = ["raster.py", "subdiv.py", "subdiv_substitutes.py", "lod.py", "aa.py", "gi.py", "pages.py"]


def main(names: list[str]) -> int:
    failed = []
    for name in names or SCRIPTS:
        path = HERE / name
        if not path.exists():
            print(f"[run_all] {name}: not present, nothing to run")
            continue
        print(f"[run_all] {name}", flush=True)
        module = f"benchmarks.{path.stem}"
        if subprocess.run([sys.executable, "-m", module], cwd=HERE.parent).returncode:
            failed.append(name)
    from benchmarks import sync_docs

    sync_docs.main([])
    if failed:
        print(f"[run_all] failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    sys.exit(main(sys.argv[1:]))
