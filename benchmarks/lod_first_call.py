"""First-call latency of ``lod.cut`` and ``lod.update`` in a fresh process (what a user feels).

Sizes: ``demo`` (the demo part's: the Cornell box, 2^16 surfels, two pinhole views at 320 x
320, tau = 4) and ``command`` (``jaxrtg lod-cut``'s defaults: 2^16 surfels, 256 hemisphere
views at R = 64, tau = 1). Steps, each timed alone, results blocked on: importing jaxrtg.lod;
sampling surfels and building the tree; the first cut (the count that sizes its buffers, the
compiles, the call); a second cut (steady); the first update (the update program compiles);
the second update (for hemisphere views the first certified one: the same program, nothing
compiles); a steady update.

    .venv/bin/python -m benchmarks.lod_first_call demo

prints ``FIRST-CALL {json}``; ``benchmarks/lod.py`` runs it for every size and writes
``benchmarks/results/lod_first_call.md``.
"""

from __future__ import annotations

import json
import sys
import time

SIZES = ("demo", "command")
NOTES = ["Each size in a fresh process (no compiled program and no persistent compilation "
         "cache), steps in order; 'first cut' includes the stackless count that sizes the "
         "cut's buffers and the compiles of the count and of the cut; 'first update' the "
         "compile of the update program; 'second update' is for hemisphere views the first "
         "certified one (one program, certified or not: it compiles nothing; pinhole views, "
         "the demo's, are never certified)."]


def run(name: str) -> dict:
    out = {}
    t0 = time.perf_counter()
    import numpy as np

    import jaxrtg.lod as lod
    from jaxrtg.demos import lod as demo
    from jaxrtg.lod.scenes import random_views, surfels_of

    out["import jaxrtg.lod"] = time.perf_counter() - t0

    def step(what, fn):
        t = time.perf_counter()
        res = fn()
        for a in (res.node, res.state.lists.view) if hasattr(res, "state") else (res.center,):
            a.block_until_ready()
        out[what] = time.perf_counter() - t
        return res

    if name == "demo":
        p, n, a, _ = surfels_of("cornell", demo.SURFELS, seed=1)
        views, tau = demo._views(lod), demo.TAUS[0]

        def move(v, k):
            return lod.Views(v.positions + 1e-2 * k, v.directions, v.resolution, kind=v.kind,
                             fov_y_deg=v.fov_y_deg, up=v.up)
    else:
        p, n, a, v = surfels_of("cornell", 1 << 16, seed=0)
        views, tau = random_views(v, 256, 64, seed=0), 1.0

        def move(v, k):
            return lod.Views(v.positions + 1e-2 * k, v.directions, v.resolution)
    tree = step("build the tree", lambda: lod.build_tree(p, n, a))
    c = step("first cut", lambda: lod.cut(tree, views, tau))
    c = step("second cut", lambda: lod.cut(tree, views, tau, out=c))
    c = step("first update", lambda: lod.update(tree, c, move(views, 1)))
    c = step("second update", lambda: lod.update(tree, c, move(views, 2)))
    out["second update certified"] = float(c.stats["certified_update"])
    c = step("third update", lambda: lod.update(tree, c, move(views, 3)))
    out["pairs"] = float(len(c))
    return {k: float(np.round(x, 4)) for k, x in out.items()}


if __name__ == "__main__":
    print("FIRST-CALL " + json.dumps(run(sys.argv[1] if len(sys.argv) > 1 else "demo")),
          flush=True)
