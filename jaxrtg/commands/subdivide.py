"""``jaxrtg subdivide IN OUT --level L``: Loop subdivision of a triangle mesh file (mesh in, mesh out)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("subdivide", help="Loop-subdivide a triangle mesh with basis function tables",
                       description="Read a triangle mesh (OBJ/OFF/PLY/STL), subdivide it L times with "
                                   "Loop's rules, write positions, normals (OBJ/PLY) and faces.")
    p.add_argument("input", help="input mesh file")
    p.add_argument("output", help="output mesh file (.obj, .off, .ply or .stl)")
    p.add_argument("--level", "-L", type=int, required=True, help="subdivision level L >= 1")
    p.add_argument("--scheme", default="loop", choices=["loop"], help="subdivision scheme")
    p.add_argument("--limit", action="store_true", help="push the output vertices to the limit surface")
    p.add_argument("--beta", default="warren", choices=["warren", "loop"],
                   help="interior vertex weight: Warren's (libigl) or Loop's original (OpenSubdiv)")
    p.add_argument("--boundary", default="edge", choices=["edge", "corner"],
                   help="boundary rule: B-spline boundary curves, or also pin valence-2 corners")
    p.add_argument("--normals", default="shading", choices=["shading", "limit"],
                   help="normals written to the output: subdivision shading or exact limit normals")
    p.set_defaults(func=run)


def run(args) -> int:
    import time

    import jax
    import numpy as np

    import jaxrtg

    mesh = jaxrtg.mesh.load(args.input)
    t0 = time.perf_counter()
    plan = jaxrtg.subdiv.plan(mesh, level=args.level, scheme=args.scheme, beta=args.beta,
                              boundary=args.boundary, limit=args.limit, normals=args.normals)
    t1 = time.perf_counter()
    with jax.enable_x64(True):  # files keep float64 positions
        out = jaxrtg.subdiv.evaluate(plan, np.asarray(mesh.vertices, np.float64))
        positions = np.asarray(out.positions, np.float64)
        normals = np.asarray(out.normals, np.float64)
    t2 = time.perf_counter()
    result = jaxrtg.mesh.Mesh(vertices=positions, faces=np.asarray(plan.faces), normals=normals,
                              name=f"{mesh.name}_loop{args.level}")
    jaxrtg.mesh.save(args.output, result)
    stats = plan.table_stats()
    print(f"{args.input}: {len(mesh.faces)} faces -> {args.output}: {len(plan.faces)} faces, "
          f"{plan.num_vertices} vertices (level {args.level}, {stats['configurations']} "
          f"configurations, plan {t1 - t0:.2f} s, evaluate {t2 - t1:.2f} s)")
    return 0
