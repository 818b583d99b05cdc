"""GI benchmark (``jaxrtg.gi``): quality against Mitsuba 3 and Embree, ISM agreement, speed.

Sections, one run (peers side by side in one process; medians; compile apart):

1. quality: shadow-map direct vs Mitsuba direct; IR with exact visibility (Embree) vs Mitsuba's
   one bounce at ~900 and ~3500 VPLs; the clamp's cost; IR with ISMs vs IR exact (same VPLs);
2. ISM agreement with exact visibility, ``points="cut"`` vs ``"uniform"`` at the same point
   budget, R = 16, 32, 64 (pairs with both cosines > 0; false-lit / false-shadowed apart);
3. speed: a full frame (GI Cornell box, ``--vpls`` VPLs, ``--size``^2, ``--surfels``) with ISMs
   vs exact (Embree) visibility at the same VPLs and receivers, per stage (first call =
   compile included, then the median of ``--repeat`` frames); dynamic frames (the light moves
   2 mm per frame) with ``lod.update`` vs fresh cuts.

    flock /work/locks/heavy -c '.venv/bin/python benchmarks/gi.py'
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import Report  # noqa: E402
from jaxrtg.gi.ism import TAU  # noqa: E402

REFS = Path(__file__).resolve().parent / "references" / "gi"


def _mitsuba(size: int):
    from jaxrtg.image import read

    return {k: np.mean([read(REFS / f"cornell_{size}_{k}_seed{s}.exr") for s in (0, 1)], axis=0)
            for k in ("direct", "bounce1")}


def _fmt(st):
    m = st["mean_rel"]
    return f"{100 * np.max(np.abs(m)):.2f} % (max of R/G/B)", f"{100 * st['block_rms']:.2f} %"


def quality(args, rep: Report):
    import jaxrtg.gi as gi

    for size in args.quality_sizes:
        scene = gi.gi_cornell_box(width=size, height=size)
        ref = _mitsuba(size)
        ism = gi.render(scene, vpls=args.ism_vpls, spp=4, surfels=args.quality_surfels)
        m, b = _fmt(gi.image_stats(ism.direct, ref["direct"]))
        rep.add(case=f"{size}^2 direct, cube shadow maps 512^2, 4 spp", reference="Mitsuba direct",
                mean=m, block_rms=b, target="0.5 % / 3 %")
        for n in (900, 3500):
            ex = gi.render(scene, vpls=n, visibility="exact", spp=4)
            m, b = _fmt(gi.image_stats(ex.indirect, ref["bounce1"]))
            rep.add(case=f"{size}^2 IR exact visibility, {n} VPLs", reference="Mitsuba one bounce",
                    mean=m, block_rms=b, target="1 % / 8 %" if n == 900 else "- / 4 %")
            if n == 900:
                raw = gi.render(scene, vpls=n, visibility="exact", spp=4, clamp=0.0)
                cost = 1 - ex.indirect.mean() / raw.indirect.mean()
                rep.add(case=f"{size}^2 clamp d_min = {ex.stats['clamp']:.1f} mm, {n} VPLs",
                        reference="same VPLs, no clamp", mean=f"{100 * cost:.2f} % lost",
                        block_rms="", target="<= 2 %")
        same = gi.render(scene, vpls=args.ism_vpls, visibility="exact", spp=4)
        m, b = _fmt(gi.image_stats(ism.indirect, same.indirect))
        rep.add(case=f"{size}^2 IR with ISMs (R=32, cut, {args.quality_surfels} surfels), "
                     f"{args.ism_vpls} VPLs", reference="IR exact, same VPLs", mean=m,
                block_rms=b, target="5 % / 10 %")


def agreement(args, rep: Report):
    import jax.numpy as jnp

    import jaxrtg.gi as gi

    scene = gi.gi_cornell_box()
    tree = gi.surfel_tree(gi.surfels(scene, args.agree_surfels, seed=0))
    vpls = gi.sample_vpls(gi.reflective_shadow_maps(scene, resolution=128), args.agree_vpls)
    rec = gi.surfels(scene, 4096, seed=5)
    caster = gi.RayCaster(scene.vertices, scene.faces)
    exact = gi.exact_visibility(caster, vpls, rec.position, rec.normal)
    mask = np.asarray(gi.pair_mask(rec.position, rec.normal, vpls.position, vpls.normal))
    rows = []
    for r in (16, 32, 64):
        for points in ("cut", "uniform"):
            m = gi.ism(tree, vpls, r, points=points)
            vis = gi.ism_pair_visibility(m.depth, vpls.position, vpls.normal,
                                         jnp.asarray(rec.position), jnp.asarray(rec.normal),
                                         resolution=r)
            a = gi.agreement(np.asarray(vis), exact, mask)
            rows.append(dict(R=r, points=points, agree=f"{100 * a['agree']:.2f} %",
                             false_lit=a["false_lit"], false_shadowed=a["false_shadowed"],
                             pairs=a["pairs"], points_per_map=round(m.stats["splats"] / len(vpls)),
                             empty_before=f"{100 * m.stats['empty_before']:.1f} %",
                             empty_after=f"{100 * m.stats['empty_after']:.2f} %"))
            rep.add(**rows[-1])
    return rows


class _Compiles:
    """Counts XLA compilations (``jax_log_compiles`` records) while active: a steady frame
    must compile nothing."""

    def __enter__(self):
        import logging

        import jax

        self.n = 0
        self._old = jax.config.jax_log_compiles
        jax.config.update("jax_log_compiles", True)
        outer = self

        class H(logging.Handler):
            def emit(self, record):
                outer.n += "Finished XLA compilation" in record.getMessage()

        self._h = H(level=logging.DEBUG)
        self._log = logging.getLogger("jax")
        self._log.addHandler(self._h)
        return self

    def __exit__(self, *exc):
        import jax

        self._log.removeHandler(self._h)
        jax.config.update("jax_log_compiles", self._old)


def speed(args, rep: Report):
    import os

    import jaxrtg.gi as gi

    load0 = os.getloadavg()
    scene = gi.gi_cornell_box(width=args.size, height=args.size)
    out = {}
    # "ism": the tree kept, a fresh cut every frame; "ism_kept": the whole state kept, as a
    # frame loop keeps it (the same VPLs again: the cut by lod.update of the last one)
    for vis in ("ism", "ism_kept", "exact"):
        r = gi.Renderer(vpls=args.vpls, visibility=vis.split("_")[0], surfels=args.surfels)
        t0 = time.perf_counter()
        first, state = r.frame(scene)
        t_first = time.perf_counter() - t0
        if vis == "ism_kept":  # (the first update compiles lod.update's program: not steady)
            t0 = time.perf_counter()
            _, state = r.frame(scene, state=state)
            warm_update = time.perf_counter() - t0
        runs = []
        with _Compiles() as compiles:
            for _ in range(args.repeat):
                if vis == "ism":
                    state = gi.FrameState(state.vertices, state.faces, state.surfels, state.tree,
                                          None)
                t0 = time.perf_counter()
                res, state = r.frame(scene, state=state)
                runs.append((time.perf_counter() - t0, res.stats["ms"]))
        wall = statistics.median(t for t, _ in runs)
        stages = {k: statistics.median(ms[k] for _, ms in runs) for k in runs[0][1]}
        out[vis] = (wall, stages)
        how = {"ism": "tree kept, fresh cut", "ism_kept": "state kept, cut by lod.update",
               "exact": "Embree"}[vis]
        rep.add(case=f"{vis.split('_')[0]} frame, {args.vpls} VPLs, {args.size}^2, "
                     f"{args.surfels} surfels ({how})", first_call_s=round(t_first, 2),
                steady_s=round(wall, 3), compiles=compiles.n,
                stages_ms=", ".join(f"{k} {v:.0f}" for k, v in stages.items()))
    ex = out["exact"][1]
    ex_vis = ex["visibility"] + ex["gather"]
    for vis, how in (("ism", "fresh cut"), ("ism_kept", "state kept")):
        g = out[vis][1]
        ism_vis = sum(g.get(k, 0) for k in ("cut", "ism_splat", "pull_push", "gather"))
        rep.note(f"visibility + gather, same VPLs and receivers ({how}): ISM {ism_vis:.0f} ms "
                 f"(cut {g['cut']:.0f} + splat {g['ism_splat']:.0f} + pull-push "
                 f"{g['pull_push']:.0f} + gather {g['gather']:.0f}) vs Embree {ex_vis:.0f} ms "
                 f"(shadow rays {ex['visibility']:.0f} + gather {ex['gather']:.0f}) = "
                 f"{ex_vis / ism_vis:.2f}x (target >= 10x, i.e. ISM <= {ex_vis / 10:.0f} ms)")
    rep.note(f"state kept: the first frame after the first one (its lod.update compiles the "
             f"update program) took {warm_update:.2f} s, not counted in steady_s")
    rep.note(f"full ISM frame {out['ism'][0]:.3f} s steady with a fresh cut, "
             f"{out['ism_kept'][0]:.3f} s with the state kept (target <= 1 s at 1024 VPLs, "
             "128^2, 2^18 surfels); compiles: XLA compilations during the steady frames "
             "(0 = none)")
    # dynamic frames: the light moves 2 mm per frame
    r = gi.Renderer(vpls=args.vpls, surfels=args.surfels)
    _, state = r.frame(scene)
    light = scene.lights[0]
    upd, fresh, updated = [], [], []
    for f in range(1, args.frames + 1):
        moved = scene.replace(lights=(type(light)(light.position - [0, 2.0 * f, 0], light.color,
                                                  light.intensity),))
        a, state = r.frame(moved, state=state)
        b, _ = r.frame(moved, state=gi.FrameState(state.vertices, state.faces, state.surfels,
                                                  state.tree, None))
        upd.append(a.stats["ms"]["cut"])
        fresh.append(b.stats["ms"]["cut"])
        updated.append(bool(a.stats["cut_update"]))
    u, fr = statistics.median(upd[1:] or upd), statistics.median(fresh[1:] or fresh)
    rep.add(case=f"dynamic frames (light moves), {args.vpls} VPLs: cut stage", first_call_s="",
            steady_s=round(u / 1e3, 3), compiles="",
            stages_ms=f"lod.update {u:.0f} ms vs fresh lod.cut {fr:.0f} ms = {fr / u:.2f}x "
                      f"(frames by update: {sum(updated)} of {len(updated)}, the rest by the "
                      "rule's fresh cut)")
    load1 = os.getloadavg()
    rep.note(f"load average (1 min) {load0[0]:.2f} at the start, {load1[0]:.2f} at the end "
             "(2 cores shared by other sessions; run under the team lock)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--vpls", type=int, default=1024)
    ap.add_argument("--surfels", type=int, default=1 << 18)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--quality-sizes", type=int, nargs="*", default=[64])
    ap.add_argument("--quality-surfels", type=int, default=1 << 15)
    ap.add_argument("--ism-vpls", type=int, default=256)
    ap.add_argument("--agree-vpls", type=int, default=256)
    ap.add_argument("--agree-surfels", type=int, default=1 << 16)
    ap.add_argument("--sections", nargs="*", default=["quality", "agreement", "speed"])
    args = ap.parse_args(argv)
    if "quality" in args.sections:
        q = Report("gi_quality", "GI quality: jaxrtg.gi vs Mitsuba 3 and exact visibility",
                   ["case", "reference", "mean", "block_rms", "target"])
        quality(args, q)
        q.note("mean: largest relative difference of the image means (R, G, B); block_rms: RMS "
               "of 8x8-pixel block means relative to the reference mean. Mitsuba: 4096 spp x 2 "
               "seeds (benchmarks/references/gi/references.json: one-bounce block noise 0.57 % "
               "at 64^2).")
        q.write()
    if "agreement" in args.sections:
        a = Report("gi_ism", "ISM shadow tests vs exact visibility (Embree), cut vs uniform points",
                   ["R", "points", "agree", "false_lit", "false_shadowed", "pairs",
                    "points_per_map", "empty_before", "empty_after"])
        agreement(args, a)
        a.note(f"GI Cornell box, {args.agree_vpls} VPLs from the RSM, {args.agree_surfels} "
               "surfels in the tree, 4096 receiver surfels; pairs with both cosines > 0; "
               f"tau = {TAU}; "
               "uniform points: the cut's mean points per map; empty: texels on the disc.")
        a.write()
    if "speed" in args.sections:
        s = Report("gi_speed", "GI frame times (2-core CPU)",
                   ["case", "first_call_s", "steady_s", "compiles", "stages_ms"])
        speed(args, s)
        s.write()


if __name__ == "__main__":
    main()
