"""``jaxrtg lod-cut [SCENE]``: sample surfels on a scene, build the tree, cut it for N random
hemisphere views and print cut statistics (sizes per view, culled markers, tests, passes,
timings)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("lod-cut", help="ManyLoDs cut statistics for random views of a scene")
    p.add_argument("scene", nargs="?", default="cornell",
                   help="scene/mesh file (OBJ, OFF, PLY, STL) or 'cornell' (built-in, default)")
    p.add_argument("--views", type=int, default=256, help="number of random views (default 256)")
    p.add_argument("--tau", type=float, default=1.0, help="threshold in pixels (default 1)")
    p.add_argument("--surfels", type=int, default=1 << 16, help="surfels sampled (default 65536)")
    p.add_argument("--resolution", type=int, default=64, help="paraboloid map size (default 64)")
    p.add_argument("--backfaces", action="store_true", help="also cull back-facing nodes")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    import numpy as np

    import jaxrtg.lod as lod
    from jaxrtg.lod.scenes import random_views, surfels_of

    t0 = time.perf_counter()
    p, n, a, v = surfels_of(args.scene, args.surfels, seed=args.seed)
    tree = lod.build_tree(p, n, a)
    t_build = time.perf_counter() - t0
    views = random_views(v, args.views, args.resolution, seed=args.seed)
    t0 = time.perf_counter()
    c = lod.cut(tree, views, args.tau, cull_backfaces=args.backfaces)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    c = lod.cut(tree, views, args.tau, capacity=c.stats["capacity"],
                cull_backfaces=args.backfaces)
    t_run = time.perf_counter() - t0
    cnt = np.asarray(c.count)
    st = c.stats
    print(f"scene        {args.scene}: {len(p)} surfels, tree of {tree.num_nodes} nodes, "
          f"depth {tree.depth} (built in {t_build:.2f} s)")
    print(f"views        {views.num_views} hemispheres, R={views.resolution}, tau={args.tau}"
          f"{', back-face culling' if args.backfaces else ''}")
    print(f"cut          {len(c)} (view, node) pairs; per view min {cnt.min()} / mean "
          f"{cnt.mean():.1f} / max {cnt.max()}")
    print(f"culled       {len(c.culled)} markers")
    print(f"work         {st['tests']} tests in {st['passes']} passes, max live pairs "
          f"{st['max_live']}, capacity {st['capacity']} ({st['retries']} retries)")
    print(f"time         first call {t_first:.2f} s (compile included), steady {t_run * 1e3:.1f} "
          f"ms = {st['tests'] / t_run / 1e6:.1f} M tests/s")
    return 0
