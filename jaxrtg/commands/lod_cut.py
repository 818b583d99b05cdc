"""``jaxrtg lod-cut [SCENE]``: sample surfels on a scene, build the tree, cut it for N random
hemisphere views and print cut statistics (sizes per view, culled markers, tests, passes,
timings). Each stage prints when it starts and how long it took (on stderr), so a first call's
compile is never a silent wait."""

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
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the surfel sampling and of the views' positions and "
                        "directions (default 0)")
    p.set_defaults(func=run)


class _Stage:
    """Prints ``what...`` on stderr when entered and ``done in X s`` when left."""

    def __init__(self, what: str):
        self.what = what

    def __enter__(self):
        import sys
        import time

        print(f"{self.what}...", end="", flush=True, file=sys.stderr)
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        import sys
        import time

        self.seconds = time.perf_counter() - self.t0
        print(f" done in {self.seconds:.2f} s" if exc[0] is None else " failed",
              file=sys.stderr, flush=True)
        return False


def run(args) -> int:
    import time

    import numpy as np

    import jaxrtg.lod as lod
    from jaxrtg.lod.scenes import random_views, surfels_of

    with _Stage(f"sampling {args.surfels} surfels on {args.scene} and building the tree") as st:
        p, n, a, v = surfels_of(args.scene, args.surfels, seed=args.seed)
        tree = lod.build_tree(p, n, a)
    t_build = st.seconds
    views = random_views(v, args.views, args.resolution, seed=args.seed)
    with _Stage(f"first cut of {views.num_views} views (sizes its buffers and compiles; set "
                "JAXRTG_COMPILATION_CACHE=folder to keep compiled programs)") as st:
        c = lod.cut(tree, views, args.tau, cull_backfaces=args.backfaces)
        c.node.block_until_ready()
    t_first = st.seconds
    t0 = time.perf_counter()
    c = lod.cut(tree, views, args.tau, cull_backfaces=args.backfaces, out=c)
    c.node.block_until_ready()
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
    print(f"time         first call {t_first:.2f} s (sizing and compile included), steady "
          f"{t_run * 1e3:.1f} ms = {st['tests'] / t_run / 1e6:.1f} M tests/s")
    return 0
