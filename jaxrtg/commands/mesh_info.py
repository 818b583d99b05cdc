"""``jaxrtg mesh-info FILE [FILE...]``: vertex/face counts, face sizes, boundary loops, valence
histogram, extraordinary and non-manifold elements of mesh files (or built-in meshes)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("mesh-info", help="print topology facts of mesh files (OBJ, OFF, PLY, STL)")
    p.add_argument("files", nargs="*", metavar="FILE", help="mesh files")
    p.add_argument("--builtin", nargs="*", default=None, metavar="NAME",
                   help="also describe these built-in meshes (no NAME: all of them)")
    p.add_argument("--format", choices=("text", "json", "markdown"), default="text",
                   help="output format (default: text)")
    p.set_defaults(func=run)


def run(args) -> int:
    import json

    from jaxrtg.errors import InputError
    from jaxrtg.mesh import BUILTINS, load
    from jaxrtg.mesh.info import describe, format_info, markdown_table

    # --builtin absent: None; --builtin alone: [] (all of them).
    names = [] if args.builtin is None else (list(args.builtin) or list(BUILTINS))
    unknown = [n for n in names if n not in BUILTINS]
    if unknown:
        raise InputError(f"unknown built-in mesh {unknown[0]!r}; choose from {', '.join(BUILTINS)}")
    if not args.files and not names:
        raise InputError("give at least one FILE or --builtin")
    infos = [describe(BUILTINS[n]()) for n in names] + [describe(load(f)) for f in args.files]
    if args.format == "json":
        print(json.dumps(infos, indent=1))
    elif args.format == "markdown":
        print(markdown_table(infos))
    else:
        print("\n\n".join(format_info(d) for d in infos))
    return 0

