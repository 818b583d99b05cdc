"""ManyLoDs benchmark: jaxrtg ``cut`` and ``update`` vs NumPy breadth-first, numba depth-first
(1 and 2 threads) and the Python reference, side by side in one run.

Sparse grid (to keep the run near 5 minutes on 2 cores): synthetic sphere-shell trees of
2^16, 2^18, 2^20 and 2^21 surfels with 64, 256, 1024 and 4096 views, plus surfels sampled from
the shared Cornell box (2^18 surfels, 256 views). Views are hemispheres (R = 64) inside the
scene; tau is chosen per case for 1k-30k nodes per view. The Python reference runs on the
smallest case only.

    .venv/bin/python -m benchmarks.lod
"""

from __future__ import annotations

import os
import time

if __name__ == "__main__":
    # two host devices, one per core, for the multi-device row (before jax is imported; when
    # another benchmark imported jax first, the row is left out and the notes say so)
    os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax
import jax.numpy as jnp
import numpy as np

import jaxrtg.lod as lod
import reference.lod as ref
from benchmarks import lod_peers
from benchmarks.harness import SHARED_DATA, Report, progress, time_call
from jaxrtg.lod import cuts as cuts_mod
from jaxrtg.lod.criterion import sin_half_angle, tree_arrays
from jaxrtg.lod.engine import buffer_rows
from jaxrtg.lod.expansion import expansion_arrays

R = 64
CASES = [  # (scene, log2 surfels, views, tau)
    ("sphere", 16, 64, 2.0),
    ("sphere", 18, 256, 2.7),
    ("sphere", 20, 1024, 2.7),
    ("sphere", 21, 4096, 5.0),
    ("cornell", 18, 256, 2.7),
]


#: Steady-state timing: a median of at least 3 calls and 0.5 s (the small cases get dozens of
#: calls: 2-device times there were bimodal, and a median of 3 moved by 40 % between runs).
TIMING = dict(repeat=3, min_time=0.5)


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


def jax_cut_compile_s(tree, views, tau, capacity):
    tr = tree_arrays(tree)
    ex = expansion_arrays(tree, tr, False)
    cfg = cuts_mod.make_config(tree, views.num_views, capacity, False)
    s = jnp.asarray(sin_half_angle(tau, views.pixel_angle), jnp.float32)
    t0 = time.perf_counter()
    ws = cuts_mod.take_workspace(cfg)
    cuts_mod._cut_jit.lower(ex, views.arrays(), s, jnp.int32(views.num_views), cfg=cfg,
                            ws=ws, outs=cuts_mod._cut_outputs(cfg)[1]).compile()
    cuts_mod.give_workspace(cfg, ws)
    return time.perf_counter() - t0, cfg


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
        first = lod.cut(tree, views, tau)  # capacity from the default guess, retried if short
        cap = int(first.stats["required_capacity"] * cuts_mod.MULTIPLIER)
        compile_s, cfg = jax_cut_compile_s(tree, views, tau, cap)
        c = lod.cut(tree, views, tau, capacity=cap)
        t_cut = time_call(lod.cut, tree, views, tau, capacity=cap, **TIMING)
        pairs, tests = len(c), c.stats["tests"]
        row = dict(case=case, surfels=m, nodes=tree.num_nodes, views=K, tau=tau,
                   **{"nodes/view": pairs / K})
        rows = {}
        rows["jaxrtg cut"] = dict(t=t_cut.median, tests=tests, passes=c.stats["passes"],
                                  compile=compile_s, mem=jax_memory_mb(cfg))
        if len(jax.devices()) >= 2:
            devs = jax.devices()[:2]
            c2 = lod.cut(tree, views, tau, devices=devs)
            cap2 = int(c2.stats["required_capacity"] * cuts_mod.MULTIPLIER)
            c2 = lod.cut(tree, views, tau, capacity=cap2, devices=devs)
            assert np.array_equal(np.asarray(c2.count), np.asarray(c.count)), "2 devices != 1"
            t_cut2 = time_call(lod.cut, tree, views, tau, capacity=cap2, devices=devs, **TIMING)
            cfg2 = cuts_mod.make_config(tree, -(-K // 2), cap2, False)
            rows["jaxrtg cut, 2 devices"] = dict(t=t_cut2.median, tests=tests,
                                                 passes=c2.stats["passes"], compile=float("nan"),
                                                 mem=2 * jax_memory_mb(cfg2))
        # updates after small motion (1e-3 of the scene size per frame) vs a fresh cut of the
        # moved views: the first update after a cut tests every item (and computes margins), a
        # steady-state update (from an update) keeps the certified items untested
        mv = moved(views, rng, 1e-3)
        mv2 = moved(mv, rng, 1e-3)
        u = lod.update(tree, c, mv, tau, capacity=cap)
        fresh = lod.cut(tree, mv, tau, capacity=cap)
        assert np.array_equal(np.asarray(u.count), np.asarray(fresh.count)), "update != fresh"
        u2 = lod.update(tree, u, mv2, tau, capacity=cap)
        fresh2 = lod.cut(tree, mv2, tau, capacity=cap)
        assert np.array_equal(np.asarray(u2.count), np.asarray(fresh2.count)), "update != fresh"
        assert u2.stats["certified_update"]
        t_upd = time_call(lod.update, tree, c, mv, tau, capacity=cap, **TIMING)
        # the steady update and the fresh cut it is compared with, in alternating rounds (the
        # small cases' times are bimodal across a run; the ratio should see the same modes)
        rounds = [(time_call(lod.update, tree, u, mv2, tau, capacity=cap, **TIMING),
                   time_call(lod.cut, tree, mv2, tau, capacity=cap, **TIMING))
                  for _ in range(3)]
        t_cert = sorted((r[0] for r in rounds), key=lambda t: t.median)[1]
        t_fresh = sorted((r[1] for r in rounds), key=lambda t: t.median)[1]
        rows["jaxrtg update, first after a cut"] = dict(
            t=t_upd.median, tests=u.stats["tests"], passes=u.stats["passes"], compile=float("nan"),
            mem=jax_memory_mb(cfg))
        rows["jaxrtg update, steady state (certified)"] = dict(
            t=t_cert.median, tests=u2.stats["tests"], passes=u2.stats["passes"],
            compile=float("nan"), mem=jax_memory_mb(cfg))
        sub = lod.round_robin(K, max(K // 8, 1), 1)
        ua = lod.update(tree, c, mv, tau, capacity=cap, views_subset=sub)
        t_am = time_call(lod.update, tree, c, mv, tau, capacity=cap, views_subset=sub, **TIMING)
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
                 f"included); {pairs} cut pairs, {len(c.culled)} culled markers; update expanded "
                 f"{u.stats['expanded']} and collapsed {u.stats['collapsed']} pairs; the "
                 f"steady-state update kept {u2.stats['certified']} of "
                 f"{len(u) + len(u.culled)} items untested")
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
             "three such medians, the two measured in alternating rounds); `compile s` is XLA "
             "lower+compile of the cut (numba: first call incl. compile). 'tests' are the "
             "(view, node) tests of a breadth-first traversal. The 2 cores are shared with other "
             "processes during the run: ratios are from the same run, absolute times are noisy.")
    rep.write(plots=[("throughput", plot(rep.rows))])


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
