"""``describe``: the numbers ``jaxrtg mesh-info`` prints (same column meanings as
``../shared/data/SOURCES.md``), for any mesh, manifold or not."""

from __future__ import annotations

import numpy as np

from jaxrtg.mesh.mesh import Mesh
from jaxrtg.mesh.topology import (
    boundary_loops,
    boundary_vertices,
    connected_components,
    edges,
    extraordinary_vertices,
    nonmanifold_vertices,
    valences,
)


def _histogram(values: np.ndarray) -> dict[int, int]:
    keys, counts = np.unique(values, return_counts=True)
    return {int(k): int(n) for k, n in zip(keys, counts)}


def describe(mesh: Mesh) -> dict:
    """Counts and histograms that characterise a mesh's topology. Never raises on bad topology.

    Returns:
        dict with ``name``, ``vertices`` (stored), ``vertices_used`` (referenced by a face),
        ``faces``, ``kind`` ("tri", "quad" or "mixed"), ``face_sizes`` {size: count}, ``edges``,
        ``boundary_edges`` (one face), ``boundary_loops``, ``valences`` {valence: count} over
        used vertices, ``extraordinary_interior`` / ``extraordinary_boundary`` (see
        :func:`~jaxrtg.mesh.extraordinary_vertices`), ``nonmanifold_edges`` (more than two
        faces), ``nonmanifold_vertices``, ``components`` (faces connected by shared vertices),
        ``euler`` (V_used - E + F), ``creases``, ``corners`` and ``tags`` (other tag names).

    Example:
        >>> from jaxrtg.mesh import torus
        >>> d = describe(torus())
        >>> d["kind"], d["faces"], d["euler"], d["valences"]
        ('quad', 128, 0, {4: 128})
    """
    f, s = mesh.faces, mesh.face_sizes
    nv = mesh.num_vertices
    valid = np.arange(f.shape[1])[None, :] < s[:, None]
    used = np.zeros(nv, bool)
    used[f[valid]] = True
    e = edges(f, s)
    val = valences(f, s, num_vertices=nv)
    bnd = boundary_vertices(f, s, num_vertices=nv)
    xo = extraordinary_vertices(f, s, num_vertices=nv)
    sizes = _histogram(s)
    kind = "tri" if set(sizes) == {3} else "quad" if set(sizes) == {4} else "mixed"
    return {
        "name": mesh.name,
        "vertices": nv,
        "vertices_used": int(used.sum()),
        "faces": mesh.num_faces,
        "kind": kind,
        "face_sizes": sizes,
        "edges": e.num_edges,
        "boundary_edges": int(e.boundary.sum()),
        "boundary_loops": len(boundary_loops(f, s)),
        "valences": _histogram(val[used]),
        "extraordinary_interior": int((~bnd[xo]).sum()),
        "extraordinary_boundary": int(bnd[xo].sum()),
        "nonmanifold_edges": int(e.nonmanifold.sum()),
        "nonmanifold_vertices": int(len(nonmanifold_vertices(f, s))),
        "components": connected_components(f, s)[1],
        "euler": int(used.sum()) - e.num_edges + mesh.num_faces,
        "creases": int(len(mesh.creases)),
        "corners": int(len(mesh.corners)),
        "tags": sorted({t[0] for t in mesh.tags}),
    }


def _hist_text(h: dict) -> str:
    return ",".join(f"{k}:{v}" for k, v in h.items())


def format_info(info: dict) -> str:
    """Human-readable block (str, one line per fact) for ``info``, one :func:`describe` result."""
    rows = [
        ("vertices", f"{info['vertices']} stored, {info['vertices_used']} used"),
        ("faces", f"{info['faces']} {info['kind']} ({_hist_text(info['face_sizes'])})"),
        ("edges", f"{info['edges']} ({info['boundary_edges']} boundary, "
                  f"{info['nonmanifold_edges']} non-manifold)"),
        ("boundary loops", str(info["boundary_loops"])),
        ("valences", _hist_text(info["valences"])),
        ("extraordinary", f"{info['extraordinary_interior']} interior / "
                          f"{info['extraordinary_boundary']} boundary"),
        ("non-manifold", f"{info['nonmanifold_edges']} edges, {info['nonmanifold_vertices']} vertices"),
        ("components", str(info["components"])),
        ("euler", str(info["euler"])),
        ("tags", f"{info['creases']} crease edges, {info['corners']} corners"
                 + (", " + ", ".join(info["tags"]) if info["tags"] else "")),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join([info["name"]] + [f"  {k:<{width}}  {v}" for k, v in rows])


#: Columns of :func:`markdown_table`, in SOURCES.md order.
TABLE_COLUMNS = ("name", "V (used)", "F", "faces", "boundary edges", "boundary loops",
                 "extraordinary int./bnd", "comps", "non-manifold edges / vertices", "valences")


def markdown_table(infos: list[dict]) -> str:
    """A Markdown table (str) of ``infos``, a list of :func:`describe` results, one row each, with
    the columns of the shared data's SOURCES.md."""
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    for d in infos:
        cells = [f"`{d['name']}`", str(d["vertices_used"]), str(d["faces"]),
                 f"{d['kind']} ({_hist_text(d['face_sizes'])})", str(d["boundary_edges"]),
                 str(d["boundary_loops"]), f"{d['extraordinary_interior']} / {d['extraordinary_boundary']}",
                 str(d["components"]), f"{d['nonmanifold_edges']} / {d['nonmanifold_vertices']}",
                 _hist_text(d["valences"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
