"""Same-run A/B of the lod benchmark's timings between two checkouts (before and after a change).

Each case is measured in a fresh process per checkout, the checkouts alternating round by round
(A B A B ...), so both see the same machine state; ratios are medians over the rounds of B / A
(below 1: B is faster). Both checkouts are timed by :mod:`benchmarks.lod_timing` (a cut as a
frame loop, an update from a fresh copy of its previous cut each call), whichever API they have.

    flock /work/locks/heavy -c '.venv/bin/python benchmarks/lod_ab.py --base ../old-checkout'

Writes ``benchmarks/results/lod_ab.md`` and ``.json``. ``--cases 0,4`` picks cases of
``benchmarks/lod.py``'s list; ``--rounds`` sets the rounds (default 3).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NEW = HERE.parent
ROWS = ["cut, 1 device", "cut, 2 devices", "update, first after a cut", "update, steady state",
        "update, 1/8 of views", "cut (moved views)"]


def _timing_module():
    spec = importlib.util.spec_from_file_location("lod_timing", HERE / "lod_timing.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def measure(case: int) -> dict:
    """ms per call of each row of ``ROWS`` for case ``case``, with whatever jaxrtg is first on
    sys.path (run with PYTHONPATH at the checkout)."""
    import jax
    import numpy as np

    import jaxrtg.lod as lod
    from benchmarks import lod as bench

    tm = _timing_module()
    scene, lg, K, tau = bench.CASES[case]
    rng = np.random.default_rng(lg * 7 + K)
    m = 1 << lg
    p, n, a = bench.sphere_surfels(m, rng) if scene == "sphere" else bench.cornell_surfels(m, rng)
    tree = lod.build_tree(p, n, a)
    center = np.zeros(3) if scene == "sphere" else np.full(3, 0.5)
    views = bench.inside_views(K, rng, center, 0.5 if scene == "sphere" else 0.4)
    first = lod.cut(tree, views, tau)
    cap = int(first.stats["required_capacity"] * 1.5)
    del first
    out = {"cut, 1 device": tm.cut_timing(lod, tree, views, tau, cap).median}
    if len(jax.devices()) >= 2:
        devs = jax.devices()[:2]
        c2 = lod.cut(tree, views, tau, devices=devs)
        cap2 = int(c2.stats["required_capacity"] * 1.5)
        del c2
        out["cut, 2 devices"] = tm.cut_timing(lod, tree, views, tau, cap2, devices=devs).median
    mv = bench.moved(views, rng, 1e-3)
    mv2 = bench.moved(mv, rng, 1e-3)
    c = lod.cut(tree, views, tau, capacity=cap)
    u = lod.update(tree, tm.clone(lod, c) if tm.owns_state(lod) else c, mv, tau, capacity=cap)
    out["update, first after a cut"] = tm.update_timing(lod, tree, c, mv, tau, cap).median
    rounds = [(tm.update_timing(lod, tree, u, mv2, tau, cap).median,
               tm.cut_timing(lod, tree, mv2, tau, cap).median) for _ in range(3)]
    out["update, steady state"] = sorted(r[0] for r in rounds)[1]
    out["cut (moved views)"] = sorted(r[1] for r in rounds)[1]
    sub = lod.round_robin(K, max(K // 8, 1), 1)
    out["update, 1/8 of views"] = tm.update_timing(lod, tree, c, mv, tau, cap,
                                                   views_subset=sub).median
    return {k: v * 1e3 for k, v in out.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the checkout before the change (A)")
    ap.add_argument("--new", default=str(NEW), help="the checkout after it (B; default this one)")
    ap.add_argument("--cases", default=None, help="comma-separated case indices (default all)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--measure", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure is not None:
        print("AB-RESULT " + json.dumps(measure(args.measure)), flush=True)
        return
    sys.path.insert(0, str(NEW))
    from benchmarks import lod as bench
    from benchmarks.harness import Report

    cases = range(len(bench.CASES)) if args.cases is None else \
        [int(x) for x in args.cases.split(",")]
    trees = {"A": Path(args.base).resolve(), "B": Path(args.new).resolve()}
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    rep = Report("lod_ab", "lod benchmark A/B: ms per call before (A) and after (B), same run",
                 ["case", "row", "A ms", "B ms", "B / A", "rounds"])
    rep.note(f"A: {trees['A']}; B: {trees['B']}. Each round measures each case in a fresh "
             "process per checkout, alternating which goes first; B / A is the median over the "
             "rounds of the per-round ratios.")
    for case in cases:
        runs = {"A": [], "B": []}
        for r in range(args.rounds):
            for side in ("A", "B") if r % 2 == 0 else ("B", "A"):
                res = subprocess.run(
                    [sys.executable, str(HERE / "lod_ab.py"), "--base", ".", "--measure",
                     str(case)], cwd=trees[side], env={**env, "PYTHONPATH": str(trees[side])},
                    capture_output=True, text=True)
                line = [x for x in res.stdout.splitlines() if x.startswith("AB-RESULT ")]
                if res.returncode or not line:
                    raise SystemExit(f"{side} case {case} failed:\n{res.stderr[-3000:]}")
                runs[side].append(json.loads(line[0][len("AB-RESULT "):]))
                print(f"case {case} round {r} {side}: {runs[side][-1]}", file=sys.stderr)
        scene, lg, K, _ = bench.CASES[case]
        for row in ROWS:
            if row not in runs["A"][0]:
                continue
            a = [x[row] for x in runs["A"]]
            b = [x[row] for x in runs["B"]]
            ratio = statistics.median(y / x for x, y in zip(a, b))
            rep.add(case=f"{scene} 2^{lg} x {K}", row=row, **{
                "A ms": statistics.median(a), "B ms": statistics.median(b), "B / A": ratio,
                "rounds": args.rounds})
        rep.write()  # (after each case: a run cut short keeps the cases it finished)


if __name__ == "__main__":
    main()
