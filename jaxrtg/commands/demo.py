"""``jaxrtg demo``: run every capability on built-in data and write what it makes."""

from __future__ import annotations

import importlib
import pkgutil
import time
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="run every capability on built-in data; write images and a summary")
    p.add_argument("--out", default="out", help="output folder")
    names = part_names()
    p.add_argument("--only", nargs="+", default=None, choices=names, metavar="PART",
                   help=f"run only these parts, of: {', '.join(names)}")
    p.set_defaults(func=run)


def part_names() -> list[str]:
    """The demo parts' module names (without importing them)."""
    import jaxrtg.demos as demos

    return sorted(m.name for m in pkgutil.iter_modules(demos.__path__))


def parts():

    modules = [importlib.import_module(f"jaxrtg.demos.{m}") for m in part_names()]
    return sorted(modules, key=lambda m: (getattr(m, "ORDER", 100), m.__name__))


def run(args) -> int:
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = [m for m in parts() if args.only is None or m.__name__.rsplit(".", 1)[1] in args.only]
    rows = []
    bar = tqdm(chosen, desc="demo", unit="part")
    for module in bar:
        name = module.__name__.rsplit(".", 1)[1]
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        for row in module.run(out):
            row.setdefault("part", name)
            row["seconds"] = f"{time.perf_counter() - t0:.1f}"
            rows.append(row)
    keys = ["part", "what", "file", "seconds"]
    extra = sorted({k for r in rows for k in r} - set(keys))
    cols = keys[:3] + extra + keys[3:]
    lines = ["# jaxrtg demo", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(r.get(c, "")) for c in cols) + " |" for r in rows]
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    print(summary.read_text())
    print(f"wrote {len(rows)} results to {out}/")
    return 0
