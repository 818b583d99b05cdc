"""``jaxrtg subdivide IN OUT --level L``: subdivide a mesh file (mesh in, mesh out).

The arguments are checked before any work: the input exists, the output's extension is a mesh
format and its folder is writable, the options are valid for the scheme.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("subdivide", help="subdivide a mesh (Loop, Catmull-Clark, bilinear) with basis function tables",
                       description="Read a mesh (OBJ/OFF/PLY/STL; OBJ keeps OpenSubdiv crease, corner "
                                   "and hole tags), subdivide it L times, write positions, normals "
                                   "(OBJ/PLY) and faces (quads for catmark and bilinear; STL gets "
                                   "triangles).")
    p.add_argument("input", help="input mesh file")
    p.add_argument("output", help="output mesh file (.obj, .off, .ply or .stl)")
    p.add_argument("--level", "-L", type=int, required=True, help="subdivision level L >= 1")
    p.add_argument("--scheme", default="loop", choices=["loop", "catmark", "bilinear"],
                   help="subdivision scheme (default: loop; catmark is Catmull-Clark)")
    p.add_argument("--limit", action="store_true", help="push the output vertices to the limit surface")
    p.add_argument("--beta", default=None, choices=["warren", "loop"],
                   help="loop's interior vertex weight: Warren's (libigl, the default) or Loop's "
                        "original (OpenSubdiv)")
    p.add_argument("--boundary", default=None, choices=["edge", "edgecorner", "corner", "none"],
                   help="boundary rule (default: the file's interpolateboundary tag, else edge): "
                        "B-spline boundary curves, also pinned one-face corners, or none "
                        "(boundary faces become holes)")
    p.add_argument("--crease-method", default=None, choices=["uniform", "chaikin"],
                   help="semi-sharp crease decay (default: the file's creasemethod tag, else uniform)")
    p.add_argument("--normals", default="shading", choices=["shading", "limit"],
                   help="normals written to the output: subdivision shading or exact limit normals")
    p.set_defaults(func=run)


def run(args) -> int:
    import time
    from pathlib import Path

    import jax
    import numpy as np

    import jaxrtg
    from jaxrtg.mesh.io import _format, check_writable

    src, dst = Path(args.input), Path(args.output)
    _format(dst, None)                 # the output's extension first: before reading anything
    check_writable(dst)
    if args.level is None or args.level < 1:
        raise jaxrtg.InputError(f"level must be >= 1, got {args.level}")
    if args.beta is not None and args.scheme != "loop":
        raise jaxrtg.InputError("--beta applies to --scheme loop only")
    mesh = jaxrtg.mesh.load(src)
    t0 = time.perf_counter()
    plan = jaxrtg.subdiv.plan(mesh, level=args.level, scheme=args.scheme, beta=args.beta,
                              boundary=args.boundary, crease_method=args.crease_method,
                              limit=args.limit, normals=args.normals)
    t1 = time.perf_counter()
    with jax.enable_x64(True):  # files keep float64 positions
        out = jaxrtg.subdiv.evaluate(plan, np.asarray(mesh.vertices, np.float64))
        positions = np.asarray(out.positions, np.float64)
        normals = np.asarray(out.normals, np.float64)
    t2 = time.perf_counter()
    faces = plan.triangles if _format(dst, None) == "stl" else plan.faces
    result = jaxrtg.mesh.Mesh(vertices=positions, faces=np.asarray(faces), normals=normals,
                              name=f"{mesh.name}_{args.scheme}{args.level}")
    jaxrtg.mesh.save(dst, result)
    stats = plan.table_stats()
    print(f"{src}: {len(mesh.faces)} faces -> {dst}: {len(faces)} faces, "
          f"{plan.num_vertices} vertices ({args.scheme} level {args.level}, "
          f"{stats['configurations']} configurations, plan {t1 - t0:.2f} s, evaluate "
          f"{t2 - t1:.2f} s)")
    return 0
