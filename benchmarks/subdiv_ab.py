"""Same-run A/B of the subdivision evaluation against an earlier commit (no speed loss check).

The earlier commit's ``jaxrtg`` is checked out into a temporary git worktree; rounds alternate
between a process importing it (A) and one importing this checkout (B), each timing the same
Loop cases on BigGuy (one frame and 16 frames, float32), so machine load hits both alike.
Per case, B/A of the medians over rounds; within 10 % is the target.

A's frame loop is its pooled ``evaluate(plan, V)`` (results recycled by reference count) and
its donated ``evaluate_into``; B's is ``evaluate(plan, V, out=previous)`` (explicit donation);
"fresh" is A's ``recycle=False`` and B's ``evaluate`` without ``out``. The substitutes (linear,
QAS) are timed the same way on both sides.

Run: ``flock /work/locks/heavy .venv/bin/python benchmarks/subdiv_ab.py [COMMIT]`` (default:
the commit before the explicit-donation API, 9007eb9). Writes
``benchmarks/results/subdiv_ab.{md,json}``.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.harness import SHARED_DATA, Report  # noqa: E402

BASE = "9007eb9"
ROUNDS = 3
CASES = [(3, 1), (4, 1), (5, 1), (3, 16), (4, 16)]

CHILD = r"""
import json, sys, time
import numpy as np, jax, jax.numpy as jnp
sys.path.insert(0, sys.argv[1])
import jaxrtg
from benchmarks.harness import time_call, block
side = sys.argv[2]
m = jaxrtg.mesh.load(sys.argv[3])
V0 = np.asarray(m.vertices, np.float32)
out = {}
for L, T in json.loads(sys.argv[4]):
    p = jaxrtg.subdiv.plan(m.faces, level=L)
    rng = np.random.default_rng(0)
    V = jnp.asarray(V0 if T == 1 else V0[None] + rng.normal(scale=1e-3, size=(T,) + V0.shape).astype(np.float32))
    kw = dict(warmup=3, repeat=9, min_time=0.3)
    if side == "A":
        loop = time_call(lambda: jaxrtg.subdiv.evaluate(p, V), **kw).median
        state = [jaxrtg.subdiv.empty_output(p, V)]
        def step():
            state[0] = jaxrtg.subdiv.evaluate_into(p, V, state[0])
            return state[0]
        donated = time_call(step, **kw).median
        fresh = time_call(lambda: jaxrtg.subdiv.evaluate(p, V, recycle=False), **kw).median
    else:
        state = [block(jaxrtg.subdiv.evaluate(p, V))]
        def step():
            state[0] = jaxrtg.subdiv.evaluate(p, V, out=state[0])
            return state[0]
        loop = donated = time_call(step, **kw).median
        fresh = time_call(lambda: jaxrtg.subdiv.evaluate(p, V), **kw).median
    out[f"L{L} T{T}"] = dict(loop=loop * 1e3 / T, donated=donated * 1e3 / T, fresh=fresh * 1e3 / T)
    if T == 1 and L == 4:
        for meth in ("linear", "qas"):
            f = jax.jit(lambda v, meth=meth: jaxrtg.subdiv.substitute(v, m.faces, method=meth, level=L))
            out[f"L{L} T{T}"][meth] = time_call(f, V, **kw).median * 1e3
print(json.dumps(out))
"""


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    base = argv[0] if argv else BASE
    mesh = SHARED_DATA / "meshes" / "loop" / "bigguy_tri.obj"
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), base],
                       check=True, capture_output=True)
        try:
            runs = {"A": [], "B": []}
            for _ in range(ROUNDS):
                for side, path in (("A", old), ("B", ROOT)):
                    r = subprocess.run([sys.executable, "-c", CHILD, str(path), side, str(mesh),
                                        json.dumps(CASES)], capture_output=True, text=True,
                                       check=True, cwd=str(path))
                    runs[side].append(json.loads(r.stdout.strip().splitlines()[-1]))
                    print(side, runs[side][-1], flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           capture_output=True)
    rep = Report("subdiv_ab", f"Subdivision evaluate: this checkout (B) vs {base} (A), same run, BigGuy Loop",
                 ["case", "row", "A_ms", "B_ms", "B_over_A"])
    for case in runs["A"][0]:
        for row in runs["A"][0][case]:
            a = statistics.median(r[case][row] for r in runs["A"])
            b = statistics.median(r[case][row] for r in runs["B"])
            rep.add(case=case, row=row, A_ms=a, B_ms=b, B_over_A=b / a)
    rep.note(f"Medians over {ROUNDS} alternating rounds (A, B, A, B, ...), each a fresh process; "
             "ms per frame, float32.")
    rep.note("loop: A's pooled evaluate (recycled results) vs B's evaluate(out=previous); donated: "
             "A's evaluate_into vs B's evaluate(out=); fresh: A's recycle=False vs B's evaluate "
             "without out; linear, qas: the substitutes under jax.jit, one frame.")
    rep.write()


if __name__ == "__main__":
    main()
