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
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks.harness import Report  # noqa: E402


def run(size: int, vpls: int, surfels: int, frames: int) -> dict:
    import jaxrtg.gi as gi

    scene = gi.gi_cornell_box(width=size, height=size)
    r = gi.Renderer(vpls=vpls, surfels=surfels)
    _, state = r.frame(scene)
    light = scene.lights[0]
    upd, fresh, certified, updated, wide, motion = [], [], [], [], [], []
    for f in range(1, frames + 1):
        moved = scene.replace(lights=(type(light)(light.position - [0, 2.0 * f, 0], light.color,
                                                  light.intensity),))
        before = state.cut.state.pose.copy()
        a, state = r.frame(moved, state=state)
        b, _ = r.frame(moved, state=gi.FrameState(state.vertices, state.faces, state.surfels,
                                                  state.tree, None))
        assert not b.stats["cut_update"]
        d = np.linalg.norm(state.cut.state.pose[:, :3] - before[:, :3], axis=1)
        motion.append((float(np.median(d)), float(np.percentile(d, 90)), float(d.max())))
        updated.append(bool(a.stats["cut_update"]))
        upd.append(a.stats["ms"]["cut"])
        fresh.append(b.stats["ms"]["cut"])
        certified.append(bool(state.cut.stats.get("certified_update", False)))
        wide.append(bool(state.cut.state.wide))
    return dict(update_first_ms=upd[0], update_ms=statistics.median(upd[1:]),
                fresh_first_ms=fresh[0], fresh_ms=statistics.median(fresh[1:]),
                certified=certified, updated=updated, wide=wide, motion=motion,
                pairs=len(state.cut), update_all=upd, fresh_all=fresh)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--vpls", type=int, default=1024)
    ap.add_argument("--surfels", type=int, default=1 << 18)
    ap.add_argument("--frames", type=int, default=6)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    res = run(args.size, args.vpls, args.surfels, args.frames)
    load1 = os.getloadavg()
    rep = Report("lod_dynamic", "Dynamic gi frames: the cut stage by lod.update vs a fresh lod.cut",
                 ["case", "path", "first dynamic frame ms", "steady ms (median)", "ratio"])
    case = f"Cornell {args.size}^2, {args.vpls} VPLs, {args.surfels} surfels"
    ratio = res["fresh_ms"] / res["update_ms"]
    rep.add(case=case, path="Renderer's rule (lod.update of the previous frame's cut where the "
                             "VPLs moved a little, else a fresh cut over its buffers)",
            **{"first dynamic frame ms": round(res["update_first_ms"], 1),
               "steady ms (median)": round(res["update_ms"], 1), "ratio": round(ratio, 2)})
    rep.add(case=case, path="lod.cut (fresh)",
            **{"first dynamic frame ms": round(res["fresh_first_ms"], 1),
               "steady ms (median)": round(res["fresh_ms"], 1), "ratio": 1.0})
    rep.note(f"{args.frames} frames, the light 2 mm further each; both paths render every frame "
             "in one process (state first, then fresh); steady: median of frames 2 onward; "
             "ratio: fresh cut over the state's path, same run. The first dynamic frame's update "
             "includes the update program's compile (one program, certified or not). Per frame: "
             f"update chosen by the rule (gi.renderer.small_motion) {res['updated']}; certified "
             f"updates {res['certified']}; wide program remembered {res['wide']}; VPL motion "
             "(median / p90 / max mm) "
             f"{[tuple(round(x, 1) for x in m) for m in res['motion']]}; {res['pairs']} cut "
             f"pairs in the last frame. Per-frame ms: state's path "
             f"{[round(x) for x in res['update_all']]}, fresh "
             f"{[round(x) for x in res['fresh_all']]}.")
    rep.note(f"load average (1 min) {load0[0]:.2f} at the start, {load1[0]:.2f} at the end "
             "(2 cores; run under the team lock)")
    rep.write()
    print(rep.markdown())


if __name__ == "__main__":
    main()
