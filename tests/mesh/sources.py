"""The property tables of ../shared/data/SOURCES.md, parsed: the outside numbers that loader and
mesh-info tests compare against."""

from __future__ import annotations

import functools
import re

from tests.conftest import shared_path


@functools.lru_cache(maxsize=1)
def table() -> dict[str, dict]:
    """{relative path under shared/data: row} for every mesh row of SOURCES.md."""
    rows = {}
    for line in shared_path("SOURCES.md").read_text().splitlines():
        if not line.startswith("| `"):
            continue
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        name = c[0].strip("`")
        rel = name if "/" in name else f"meshes/creases/opensubdiv/{name}"
        interior, boundary = (int(x) for x in c[5].split("/"))
        row = dict(path=rel, V=int(c[1]), F=int(c[2]), kind=c[3].split()[0],
                   sizes={int(k): int(v) for k, v in re.findall(r"(\d+):(\d+)", c[3])},
                   boundary_edges=int(c[4]), xo_interior=interior, xo_boundary=boundary,
                   comps=int(c[6]), nonmanifold_edges=int(c[7]), tags={})
        if len(c) > 8 and rel.startswith("meshes/creases"):
            row["tags"] = {k: int(v) for k, v in re.findall(r"([a-z]+):(\d+)", c[8])}
        rows[rel] = row
    return rows


def mesh_rows(prefix: str = "meshes/") -> list[dict]:
    return [r for k, r in table().items() if k.startswith(prefix)]
