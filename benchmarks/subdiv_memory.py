"""Peak memory of planning and evaluating one frame against the plan's estimate (getrusage).

Each case runs in a fresh process: the mesh is loaded, the high-water mark of the resident set
(``ru_maxrss``) is read, then ``plan`` and one float32 ``evaluate`` run, and the growth of the
high-water mark is the case's peak. ``jaxrtg.subdiv.memory.estimate`` must bound it (the plan
refuses a level when the estimate exceeds the budget, so an estimate below the peak lets a
process die allocating). Writes ``benchmarks/results/subdiv_memory.{md,json}``.

Run: ``flock /work/locks/heavy .venv/bin/python benchmarks/subdiv_memory.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import Report  # noqa: E402

CASES = [("loop/bigguy_tri.obj", "loop", 3), ("loop/bigguy_tri.obj", "loop", 4),
         ("loop/bigguy_tri.obj", "loop", 5), ("loop/bunny.off", "loop", 4),
         ("loop/ico4.obj", "loop", 5), ("quad/bigguy.obj", "catmark", 3),
         ("quad/bigguy.obj", "catmark", 4), ("quad/bigguy.obj", "catmark", 5),
         ("quad/spot_control_mesh.obj", "catmark", 6)]

CHILD = r"""
import json, resource, sys
import numpy as np
import jax
import jaxrtg
from jaxrtg.subdiv.memory import estimate
path, scheme, level = sys.argv[1], sys.argv[2], int(sys.argv[3])
m = jaxrtg.mesh.load(path)
V = np.asarray(m.vertices, np.float32)
jax.block_until_ready(jax.numpy.zeros(1))
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
p = jaxrtg.subdiv.plan(m, level=level, scheme=scheme)
after_plan = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
out = jax.block_until_ready(jaxrtg.subdiv.evaluate(p, V))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(dict(vertices=p.num_vertices, faces=len(p.faces), plan=after_plan - before,
                      peak=peak - before, estimate=estimate(p.num_vertices, len(p.faces)))))
"""


def main() -> None:
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes"
    rep = Report("subdiv_memory", "Peak memory of plan + one evaluate vs the plan's estimate", [
        "mesh", "scheme", "L", "out_vertices", "out_faces", "plan_MB", "peak_MB", "estimate_MB",
        "estimate_over_peak", "peak_bytes_per_vertex"])
    for rel, scheme, level in CASES:
        res = subprocess.run([sys.executable, "-c", CHILD, str(data / rel), scheme, str(level)],
                             capture_output=True, text=True, check=True)
        r = json.loads(res.stdout.strip().splitlines()[-1])
        rep.add(mesh=Path(rel).stem, scheme=scheme, L=level, out_vertices=r["vertices"],
                out_faces=r["faces"], plan_MB=r["plan"] / 1e6, peak_MB=r["peak"] / 1e6,
                estimate_MB=r["estimate"] / 1e6, estimate_over_peak=r["estimate"] / max(r["peak"], 1),
                peak_bytes_per_vertex=r["peak"] / r["vertices"])
        print(rep.rows[-1], flush=True)
    rep.note("peak: growth of the process's resident high-water mark (getrusage ru_maxrss) from "
             "after loading the mesh to after plan + one float32 evaluate, fresh process per case "
             "(compile included).")
    rep.note("estimate: jaxrtg.subdiv.memory.estimate(output vertices, output faces); it must "
             "stay above the peak (estimate_over_peak > 1) for the budget check to protect.")
    rep.write()


if __name__ == "__main__":
    main()
