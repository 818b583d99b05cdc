"""ManyLoDs benchmark: jaxrtg ``cut`` and ``update`` vs NumPy breadth-first, numba depth-first
(1 and 2 threads) and the Python reference, side by side in one run; compile times and the
first-call latency at the demo's sizes.

Sparse grid (to keep the run near 5 minutes on 2 cores): synthetic sphere-shell trees of
2^16, 2^18, 2^20 and 2^21 surfels with 64, 256, 1024 and 4096 views, plus surfels sampled from
the shared Cornell box (2^18 surfels, 256 views). Views are hemispheres (R = 64) inside the
scene; tau is chosen per case for 1k-30k nodes per view. The Python reference runs on the
smallest case only. Timing as in :mod:`benchmarks.lod_timing` (``update`` consumes its
previous cut: each timed update starts from a fresh copy of one state).

    .venv/bin/python -m benchmarks.lod

Results: ``benchmarks/results/lod.md`` / ``.json`` / ``lod_throughput.png``, and
``lod_first_call.md`` / ``.json`` (:mod:`benchmarks.lod_first_call`, run in a fresh process).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

if __name__ == "__main__":
    # two host devices, one per core, for the multi-device row (before jax is imported; when
    # another benchmark imported jax first, the row is left out and the notes say so)
    os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax
import jax.numpy as jnp
import numpy as np

import jaxrtg.lod as lod
import reference.lod as ref
from benchmarks import lod_peers, lod_summary
from benchmarks.harness import SHARED_DATA, Report, progress, time_call
from benchmarks.lod_timing import TIMING, clone, cut_timing, time_loop, update_timing
from jaxrtg.lod import cuts as cuts_mod
from jaxrtg.lod.engine import buffer_rows

R = 64
CASES = [  # (scene, log2 surfels, views, tau)
    ("sphere", 16, 64, 2.0),
    ("sphere", 18, 256, 2.7),
    ("sphere", 20, 1024, 2.7),
    ("sphere", 21, 4096, 5.0),
    ("cornell", 18, 256, 2.7),
]

#: Frames of the frame-loop row (``c = update(tree, c, views_t)``, the poses alternating).
LOOP_FRAMES = 24


def sphere_surfels(m, rng):
    p = rng.normal(size=(m, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return p, -p, np.full(m, 4 * np.pi / m)


def cornell_surfels(m, rng):
    path = SHARED_DATA / "scenes" / "cornell_box" / "original" / "cornell_box.obj"
    try:
        from jaxrtg.mesh import load

        mesh = load(path).triangulated()
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    except Exception:  # the mesh room's loader not available: trimesh directly
        import trimesh

        tm = trimesh.load(path, process=False, force="mesh")
        v, f = np.asarray(tm.vertices), np.asarray(tm.faces)
    v = (v - v.min(0)) / (v.max(0) - v.min(0)).max()  # unit-size box
    p, n, a, _ = lod.surfels_from_mesh(v, f, m, seed=int(rng.integers(1 << 30)))
    return p, n, a


def inside_views(k, rng, center, radius):
    pos = center + radius * rng.uniform(-1, 1, (k, 3))
    return lod.Views(pos, rng.normal(size=(k, 3)), R)


def moved(views, rng, step):
    d = views.directions + rng.normal(size=views.directions.shape) * step
    return lod.Views(views.positions + rng.normal(size=views.positions.shape) * step, d, R)


def compile_seconds(tree, views, tau, capacity) -> tuple[dict, object]:
    """({program: seconds of XLA lower + compile} for the cut and both update programs (without
    and with certificates), the cut's config), from shapes alone."""
    from jaxrtg.lod.state import Lists
    from jaxrtg.lod.update_kernel import seed_rows, update_jit
    from jaxrtg.lod.updates import _scratch

    def spec(x):
        return jax.ShapeDtypeStruct(np.shape(x), np.asarray(x).dtype if not hasattr(x, "dtype")
                                    else x.dtype)

    cfg = cuts_mod.make_config(tree, views.num_views, capacity, False)
    fdt = tree.dtype
    K, E, C = cfg.num_views, cfg.emit_capacity, cfg.cull_capacity
    i32 = jnp.int32
    va = {k: jax.ShapeDtypeStruct(v.shape, fdt) for k, v in views.arrays_host().items()}
    s = jax.ShapeDtypeStruct((), fdt)
    ws = tuple(jax.ShapeDtypeStruct((buffer_rows(cfg), 2), i32) for _ in range(2))

    def lists():
        ints = [jax.ShapeDtypeStruct((n,), i32) for n in (E, E, C, C)]
        return Lists(*ints, *[jax.ShapeDtypeStruct((n,), fdt) for n in (E, C)])

    out = {}
    t0 = time.perf_counter()
    cuts_mod._cut_jit.lower(tree.arrays, va, s, jax.ShapeDtypeStruct((), i32), cfg=cfg, ws=ws,
                            outs=lists()).compile()
    out["cut"] = time.perf_counter() - t0
    # one update program, certified or not (a traced flag); the wide one (x_rows = the
    # frontier) only runs when an update expands more items than the frame loop's seed buffer
    prev = dict(lists=lists(), count_e=jax.ShapeDtypeStruct((), i32),
                count_c=jax.ShapeDtypeStruct((), i32),
                offsets=jax.ShapeDtypeStruct((K + 1,), i32),
                culled_offsets=jax.ShapeDtypeStruct((K + 1,), i32))
    scratch = jax.tree.map(spec, jax.eval_shape(lambda: _scratch(cfg, fdt)))
    t0 = time.perf_counter()
    update_jit.lower(tree.arrays, va, s, prev, jax.ShapeDtypeStruct((K,), jnp.bool_),
                     jax.ShapeDtypeStruct((K, 2), fdt), jax.ShapeDtypeStruct((), fdt),
                     jax.ShapeDtypeStruct((), jnp.bool_), cfg=cfg, x_rows=seed_rows(cfg), ws=ws,
                     outs=lists(), scratch=scratch).compile()
    out["update"] = time.perf_counter() - t0
    return out, cfg


def jax_memory_mb(cfg) -> float:
    rows = buffer_rows(cfg)
    out = (cfg.emit_capacity + cfg.cull_capacity) * 2
    return (2 * rows * 2 + out) * 4 / 2**20


def main():
    import os

    cases = CASES[:1] if os.environ.get("JAXRTG_BENCH_QUICK") else CASES
    rep = Report("lod", "ManyLoDs cuts: jaxrtg vs NumPy BFS, numba DFS, Python reference",
                 ["case", "surfels", "nodes", "views", "tau", "nodes/view", "peer", "ms/frame",
                  "M tests/s", "tests", "passes", "compile s", "memory MB", "x numpy"])
    summary = []
    for scene, lg, K, tau in progress(cases, "cases"):
        rng = np.random.default_rng(lg * 7 + K)
        m = 1 << lg
        p, n, a = sphere_surfels(m, rng) if scene == "sphere" else cornell_surfels(m, rng)
        t0 = time.perf_counter()
        tree = lod.build_tree(p, n, a)
        build_s = time.perf_counter() - t0
        center = np.zeros(3) if scene == "sphere" else np.full(3, 0.5)
        views = inside_views(K, rng, center, 0.5 if scene == "sphere" else 0.4)
        case = f"{scene} 2^{lg} x {K}"
        t0 = time.perf_counter()
        first = lod.cut(tree, views, tau)  # sized by a count of every view's cut, compiled
        first.node.block_until_ready()
        first_s = time.perf_counter() - t0
        cap = int(first.stats["required_capacity"] * cuts_mod.MULTIPLIER)
        del first
        compile_s, cfg = compile_seconds(tree, views, tau, cap)
        c = lod.cut(tree, views, tau, capacity=cap)
        t_cut = cut_timing(lod, tree, views, tau, cap)
        pairs, tests = len(c), c.stats["tests"]
        row = dict(case=case, surfels=m, nodes=tree.num_nodes, views=K, tau=tau,
                   **{"nodes/view": pairs / K})
        rows = {}
        rows["jaxrtg cut"] = dict(t=t_cut.median, tests=tests, passes=c.stats["passes"],
                                  compile=compile_s["cut"], mem=jax_memory_mb(cfg))
        if len(jax.devices()) >= 2:
            devs = jax.devices()[:2]
            c2 = lod.cut(tree, views, tau, devices=devs)
            cap2 = int(c2.stats["required_capacity"] * cuts_mod.MULTIPLIER)
            c2 = lod.cut(tree, views, tau, capacity=cap2, devices=devs)
            assert np.array_equal(np.asarray(c2.count), np.asarray(c.count)), "2 devices != 1"
            t_cut2 = cut_timing(lod, tree, views, tau, cap2, devices=devs)
            cfg2 = cuts_mod.make_config(tree, -(-K // 2), cap2, False)
            rows["jaxrtg cut, 2 devices"] = dict(t=t_cut2.median, tests=tests,
                                                 passes=c2.stats["passes"], compile=float("nan"),
                                                 mem=2 * jax_memory_mb(cfg2))
        # updates after small motion (1e-3 of the scene size per frame) vs a fresh cut of the
        # moved views: the first update after a cut tests every item (and computes margins), a
        # steady-state update (from an update) keeps the certified items untested. ``c`` and
        # ``u`` stay unconsumed: every update starts from a copy of one of them
        mv = moved(views, rng, 1e-3)
        mv2 = moved(mv, rng, 1e-3)
        u = lod.update(tree, clone(lod, c), mv, tau, capacity=cap)
        fresh = lod.cut(tree, mv, tau, capacity=cap)
        assert np.array_equal(np.asarray(u.count), np.asarray(fresh.count)), "update != fresh"
        u2 = lod.update(tree, clone(lod, u), mv2, tau, capacity=cap)
        fresh2 = lod.cut(tree, mv2, tau, capacity=cap)
        assert np.array_equal(np.asarray(u2.count), np.asarray(fresh2.count)), "update != fresh"
        assert u2.stats["certified_update"]
        del fresh
        t_upd = update_timing(lod, tree, c, mv, tau, cap)
        # the steady update and the fresh cut it is compared with, in alternating rounds (the
        # small cases' times are bimodal across a run; the ratio should see the same modes)
        rounds = [(update_timing(lod, tree, u, mv2, tau, cap), cut_timing(lod, tree, mv2, tau, cap))
                  for _ in range(3)]
        t_cert = sorted((r[0] for r in rounds), key=lambda t: t.median)[1]
        t_fresh = sorted((r[1] for r in rounds), key=lambda t: t.median)[1]
        # a frame loop: c = update(tree, c, views_t), the views moving back and forth (the
        # margins shrink by each frame's motion: more suspects frame after frame)
        poses = [mv, mv2]
        state = {"c": lod.update(tree, clone(lod, u), mv2, tau, capacity=cap), "t": 0}

        def frame(st):
            st["t"] += 1
            st["c"] = lod.update(tree, st["c"], poses[st["t"] % 2], tau, capacity=cap)
            return st

        t_loop = time_loop(lambda st: frame(st), state, repeat=LOOP_FRAMES, warmup=0)
        loop_certified = state["c"].stats["certified"]
        del state
        rows["jaxrtg update, first after a cut"] = dict(
            t=t_upd.median, tests=u.stats["tests"], passes=u.stats["passes"],
            compile=compile_s["update"], mem=jax_memory_mb(cfg))
        rows["jaxrtg update, steady state (certified)"] = dict(
            t=t_cert.median, tests=u2.stats["tests"], passes=u2.stats["passes"],
            compile=compile_s["update"], mem=jax_memory_mb(cfg))
        rows[f"jaxrtg update, {LOOP_FRAMES}-frame loop"] = dict(
            t=t_loop.median, tests=float("nan"), passes=float("nan"), compile=float("nan"),
            mem=jax_memory_mb(cfg))
        sub = lod.round_robin(K, max(K // 8, 1), 1)
        ua = lod.update(tree, clone(lod, c), mv, tau, capacity=cap, views_subset=sub)
        t_am = update_timing(lod, tree, c, mv, tau, cap, views_subset=sub)
        rows["jaxrtg update, 1/8 of views (round robin)"] = dict(
            t=t_am.median, tests=ua.stats["tests"], passes=ua.stats["passes"],
            compile=float("nan"), mem=float("nan"))
        rows["jaxrtg cut (moved views)"] = dict(t=t_fresh.median, tests=fresh2.stats["tests"],
                                                passes=fresh2.stats["passes"],
                                                compile=float("nan"), mem=jax_memory_mb(cfg))
        # peers
        arr = lod_peers.arrays(tree, views, tau)
        t0 = time.perf_counter()
        (ev, en), _, np_tests = lod_peers.numpy_bfs(arr)
        t_np = time.perf_counter() - t0
        # float32 peers may disagree on a handful of exact criterion ties (rounding order)
        assert abs(ev.size - pairs) <= 1e-5 * pairs + 2, (ev.size, pairs)
        mismatch = {"numpy BFS": ev.size - pairs}
        rows["numpy BFS"] = dict(t=t_np, tests=np_tests, passes=tree.depth, compile=0.0,
                                 mem=float("nan"))
        cap_v = int(np.asarray(c.count).max() * 1.25) + 16
        cap_v = max(cap_v, int(np.asarray(c.culled.count).max() * 1.25) + 16)
        for threads in (1, 2):
            t0 = time.perf_counter()
            lod_peers.numba_dfs(arr, cap_v, tree.depth, threads)  # jit compile + warm-up
            comp = time.perf_counter() - t0
            t_nb = time_call(lod_peers.numba_dfs, arr, cap_v, tree.depth, threads, **TIMING)
            (fe, oe), _, nb_tests = lod_peers.numba_dfs(arr, cap_v, tree.depth, threads)
            assert abs(fe.size - pairs) <= 1e-5 * pairs + 2, (fe.size, pairs)
            mismatch[f"numba {threads}"] = fe.size - pairs
            rows[f"numba DFS {threads} thread{'s' if threads > 1 else ''}"] = dict(
                t=t_nb.median, tests=nb_tests, passes=0, compile=comp,
                mem=2 * K * cap_v * 4 / 2**20)
        if lg == 16:
            t0 = time.perf_counter()
            r = ref.cut(tree, views, tau)
            rows["python reference"] = dict(t=time.perf_counter() - t0,
                                            tests=int(r.stats["tests"].sum()), passes=0,
                                            compile=0.0, mem=float("nan"))
        for peer, x in rows.items():
            rep.add(**row, peer=peer, **{"ms/frame": x["t"] * 1e3,
                                         "M tests/s": x["tests"] / x["t"] / 1e6,
                                         "tests": x["tests"], "passes": x["passes"],
                                         "compile s": x["compile"], "memory MB": x["mem"],
                                         "x numpy": t_np / x["t"]})
        summary.append(dict(case=case, cut=t_cut.median, numpy=t_np,
                            cut2=rows.get("jaxrtg cut, 2 devices", {}).get("t", float("nan")),
                            numba2=rows["numba DFS 2 threads"]["t"], update=t_cert.median,
                            certified=u2.stats["certified"] / max(len(u) + len(u.culled), 1),
                            fresh=t_fresh.median, build=build_s, amortized=t_am.median))
        if any(mismatch.values()):
            rep.note(f"{case}: cut-size differences vs jaxrtg from float32 ties: {mismatch}")
        rep.note(f"{case}: tree build {build_s:.2f} s (host topology + jit refit, compile "
                 f"included); first cut {first_s:.2f} s (the sizing count, compiles, the call); "
                 f"{LOOP_FRAMES}-frame update loop: {t_loop.median * 1e3:.1f} ms per frame, "
                 f"{loop_certified} items certified in its last frame; {pairs} cut pairs, "
                 f"{len(c.culled)} culled markers; update expanded {u.stats['expanded']} and "
                 f"collapsed {u.stats['collapsed']} pairs; the steady-state update kept "
                 f"{u2.stats['certified']} of {len(u) + len(u.culled)} items untested")
    for srow in summary:
        rep.note(f"{srow['case']}: cut vs numpy BFS {srow['numpy'] / srow['cut']:.2f}x "
                 f"(target >= 2), vs numba 2 threads {srow['numba2'] / srow['cut']:.2f}x on one "
                 f"device and {srow['numba2'] / srow['cut2']:.2f}x on two (target >= 0.5); "
                 f"steady-state update vs fresh cut {srow['fresh'] / srow['update']:.2f}x "
                 f"(target >= 2); amortized update of 1/8 of the views vs fresh cut "
                 f"{srow['fresh'] / srow['amortized']:.2f}x")
    if len(jax.devices()) < 2:
        rep.note("The 2-device rows are missing: jax was imported before this script could ask "
                 "for two host devices (run it alone: python -m benchmarks.lod).")
    else:
        rep.note("2 devices: XLA_FLAGS=--xla_force_host_platform_device_count=2, the views split "
                 "in two halves, one cut per device dispatched concurrently (one core each, like "
                 "numba's two threads); results equal one device's.")
    rep.note("Timings are medians of >= 3 steady-state runs and >= 0.5 s after a warm-up "
             "(NumPy BFS: one run; the steady update and the moved views' cut: the middle of "
             "three such medians, the two measured in alternating rounds); each timed update "
             "starts from a fresh copy of its previous cut (update consumes it), made outside "
             "the timing; a cut is timed as a frame loop c = cut(..., out=c). `compile s` is XLA "
             "lower+compile of the program from shapes: the cut, the update (one program, "
             "certified or not: both update rows show it) (numba: first call incl. compile). "
             "'tests' are the (view, node) tests of a breadth-first traversal. The 2 cores are "
             "shared with other processes during the run: ratios are from the same run, "
             "absolute times are noisy.")
    rep.write(plots=[("throughput", plot(rep.rows))])
    lod_summary.write()  # (the Summary and Figures sections that docs/lod.md quotes)
    first_call_report()


def first_call_report():
    """The first-call latency at the demo's and the command's sizes, each in a fresh process
    (:mod:`benchmarks.lod_first_call`), as ``benchmarks/results/lod_first_call.md``."""
    import json
    import subprocess
    import sys

    from benchmarks import lod_first_call

    rep = Report("lod_first_call", "ManyLoDs first-call latency, fresh process (s)",
                 ["sizes", "step", "s"])
    for name in lod_first_call.SIZES:
        res = subprocess.run([sys.executable, "-m", "benchmarks.lod_first_call", name],
                             capture_output=True, text=True,
                             cwd=str(Path(__file__).resolve().parents[1]))
        line = [x for x in res.stdout.splitlines() if x.startswith("FIRST-CALL ")]
        if res.returncode or not line:
            raise SystemExit(f"first-call run {name} failed:\n{res.stderr[-3000:]}")
        for step, sec in json.loads(line[0][len("FIRST-CALL "):]).items():
            rep.add(sizes=name, step=step, s=sec)
    for note in lod_first_call.NOTES:
        rep.note(note)
    rep.write()


def plot(rows):
    """Bar chart of ms per frame (log scale) per case and peer, from the report's rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    peers = ["jaxrtg cut", "jaxrtg cut, 2 devices", "jaxrtg update, steady state (certified)",
             "numpy BFS", "numba DFS 1 thread", "numba DFS 2 threads"]
    names = list(dict.fromkeys(r["case"] for r in rows))
    for i, peer in enumerate(peers):
        vals = [next((r["ms/frame"] for r in rows if r["case"] == c and r["peer"] == peer),
                     np.nan) for c in names]
        ax.bar(np.arange(len(names)) + i * 0.14, vals, 0.14, label=peer)
    ax.set_xticks(np.arange(len(names)) + 0.35, names, rotation=15, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("ms per frame (lower is better)")
    ax.legend(fontsize=7)
    return fig


if __name__ == "__main__":
    main()
