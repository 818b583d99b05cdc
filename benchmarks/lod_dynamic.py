"""Dynamic frames for gi: the cut stage by ``lod.update`` against a fresh ``lod.cut``, side by side.

The gi benchmark's sizes (``benchmarks/gi.py``: Cornell box, 128^2, 1024 VPLs, 2^18 surfels, the
light moving 2 mm per frame). Each frame is rendered twice in the same process: once from the
previous frame's state (its cut handed to ``lod.update``) and once with the cut left out (a
fresh cut of the same VPLs). Reported per path: the first dynamic frame's cut stage (the update
program's compile included on the update path) and the median of the later frames' (steady).

    flock /work/locks/heavy .venv/bin/python -m benchmarks.lod_dynamic

Writes ``benchmarks/results/lod_dynamic.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import Report  # noqa: E402


def run(size: int, vpls: int, surfels: int, frames: int) -> dict:
    import jaxrtg.gi as gi

    scene = gi.gi_cornell_box(width=size, height=size)
    r = gi.Renderer(vpls=vpls, surfels=surfels)
    _, state = r.frame(scene)
    light = scene.lights[0]
    upd, fresh, certified = [], [], []
    for f in range(1, frames + 1):
        moved = scene.replace(lights=(type(light)(light.position - [0, 2.0 * f, 0], light.color,
                                                  light.intensity),))
        a, state = r.frame(moved, state=state)
        b, _ = r.frame(moved, state=gi.FrameState(state.vertices, state.faces, state.surfels,
                                                  state.tree, None))
        assert a.stats["cut_update"] and not b.stats["cut_update"]
        upd.append(a.stats["ms"]["cut"])
        fresh.append(b.stats["ms"]["cut"])
        certified.append(bool(state.cut.stats["certified_update"]))
    return dict(update_first_ms=upd[0], update_ms=statistics.median(upd[1:]),
                fresh_first_ms=fresh[0], fresh_ms=statistics.median(fresh[1:]),
                certified=certified, pairs=len(state.cut), update_all=upd, fresh_all=fresh)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--vpls", type=int, default=1024)
    ap.add_argument("--surfels", type=int, default=1 << 18)
    ap.add_argument("--frames", type=int, default=6)
    args = ap.parse_args(argv)
    res = run(args.size, args.vpls, args.surfels, args.frames)
    rep = Report("lod_dynamic", "Dynamic gi frames: the cut stage by lod.update vs a fresh lod.cut",
                 ["case", "path", "first dynamic frame ms", "steady ms (median)", "ratio"])
    case = f"Cornell {args.size}^2, {args.vpls} VPLs, {args.surfels} surfels"
    ratio = res["fresh_ms"] / res["update_ms"]
    rep.add(case=case, path="lod.update (previous frame's cut)",
            **{"first dynamic frame ms": round(res["update_first_ms"], 1),
               "steady ms (median)": round(res["update_ms"], 1), "ratio": round(ratio, 2)})
    rep.add(case=case, path="lod.cut (fresh)",
            **{"first dynamic frame ms": round(res["fresh_first_ms"], 1),
               "steady ms (median)": round(res["fresh_ms"], 1), "ratio": 1.0})
    rep.note(f"{args.frames} frames, the light 2 mm further each; both paths render every frame "
             "in one process (update first, then fresh); steady: median of frames 2 onward; "
             "ratio: fresh cut over update, same run. The first dynamic frame's update includes "
             "the update program's compile (one program, certified or not); certified updates: "
             f"{res['certified']}; {res['pairs']} cut pairs in the last frame. Per-frame ms: "
             f"update {[round(x) for x in res['update_all']]}, fresh "
             f"{[round(x) for x in res['fresh_all']]}.")
    rep.write()
    print(rep.markdown())


if __name__ == "__main__":
    main()
