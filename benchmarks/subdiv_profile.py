"""Where a frame of ``evaluate`` spends its time: per-op times from a JAX profile (CPU).

For each case (BigGuy, Loop L4 and Catmull-Clark L3/L4 by default; ``--cases``), float32, one
frame, the donated frame loop (``out=previous``) of a ``normals="none"`` and a shading-normals
plan: median ms per call (as in benchmarks/subdiv.py), then the XLA ops of the compiled program
summed over ``CALLS`` profiled calls (``jax.profiler.trace`` with XLA:CPU's per-thunk trace
events), grouped by kind (initial taps, coarse normals, vertex taps, gathers, matmuls, writes):
microseconds per call summed over the executor's threads (ops of one call may overlap on the
two threads, so the sum can exceed the wall time).

Run: ``flock /work/locks/heavy .venv/bin/python -m benchmarks.subdiv_profile [--cases ...]``.
Prints only (a diagnostic for docs/subdivision.md, "How evaluate spends its time").
"""

from __future__ import annotations

import argparse
import collections
import glob
import os
import re
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "")
os.environ["XLA_FLAGS"] += " --xla_cpu_enable_xprof_traceme=true"

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import SHARED_DATA, block, time_call  # noqa: E402

CASES = {"loop4": ("loop/bigguy_tri.obj", "loop", 4), "catmark3": ("quad/bigguy.obj", "catmark", 3),
         "catmark4": ("quad/bigguy.obj", "catmark", 4), "loop5": ("loop/bigguy_tri.obj", "loop", 5)}
CALLS = 20
#: op-name pattern -> kind (first match wins; names are XLA:CPU's fusion names).
KINDS = [(r"ynn_fusion|dot|custom-call", "matmul"), (r"dynamic-update-slice", "write"),
         (r"gather", "gather / taps"), (r"rsqrt|divide|maximum", "normalize"),
         (r".", "other")]


def kind(name: str) -> str:
    return next(k for pat, k in KINDS if re.search(pat, name))


def profile(fn, calls: int = CALLS) -> collections.Counter:
    """Microseconds per call of every XLA op ``fn`` runs (summed over threads)."""
    import jax

    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            for _ in range(calls):
                block(fn())
        path = sorted(glob.glob(f"{d}/**/*.xplane.pb", recursive=True))[-1]
        data = jax.profiler.ProfileData.from_file(path)
    ops: collections.Counter = collections.Counter()
    for plane in data.planes:
        for line in plane.lines:
            if line.name == "python":
                continue
            for e in line.events:
                if e.name.startswith(("ThunkExecutor", "ThreadpoolListener", "end: ")):
                    continue
                ops[e.name] += e.duration_ns / 1e3 / calls
    return ops


def main(argv=None) -> None:
    import jax.numpy as jnp
    import numpy as np

    import jaxrtg

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="loop4,catmark3,catmark4", help=f"of {','.join(CASES)}")
    ap.add_argument("--top", type=int, default=8, help="ops listed per program")
    ap.add_argument("--set", action="append", default=[], metavar="MODULE.NAME=INT",
                    help="set a jaxrtg.subdiv module constant first (an experiment), e.g. "
                         "evaluate.SHARED_MATMUL_BYTES=0")
    ap.add_argument("--normals", default="none,shading", help="plans' normals options to run")
    args = ap.parse_args(argv)
    import importlib
    for item in args.set:
        name, value = item.split("=")
        mod, attr = name.rsplit(".", 1)
        setattr(importlib.import_module(f"jaxrtg.subdiv.{mod}"), attr, int(value))
        print(f"jaxrtg.subdiv.{name} = {int(value)}")
    for name in args.cases.split(","):
        rel, scheme, L = CASES[name]
        m = jaxrtg.mesh.load(SHARED_DATA / "meshes" / rel)
        V = jnp.asarray(np.asarray(m.vertices, np.float32))
        for normals in args.normals.split(","):
            p = jaxrtg.subdiv.plan(m, level=L, scheme=scheme, normals=normals,
                                   **({"beta": "loop"} if scheme == "loop" else {}))
            state = [block(jaxrtg.subdiv.evaluate(p, V))]

            def step():
                state[0] = jaxrtg.subdiv.evaluate(p, V, out=state[0])
                return state[0]

            ms = time_call(step, warmup=3, repeat=9, min_time=0.3).ms()
            ops = profile(step)
            kinds = collections.Counter()
            for op, us in ops.items():
                kinds[kind(op)] += us
            print(f"\n{name} normals={normals}: {p.num_vertices} vertices, {len(p.groups)} groups, "
                  f"median {ms:.3f} ms/frame; op time {sum(ops.values()) / 1e3:.3f} ms/frame "
                  "summed over threads")
            print("  by kind: " + ", ".join(f"{k} {us / 1e3:.3f}" for k, us in kinds.most_common()))
            for op, us in ops.most_common(args.top):
                print(f"    {us / 1e3:8.3f} ms  {op}")


if __name__ == "__main__":
    main()
