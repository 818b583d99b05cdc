"""``load`` / ``save`` for OBJ, OFF, PLY and STL.

Rules (see docs/mesh.md):
    * OBJ and OFF are parsed here, because trimesh triangulates their polygons: faces keep their
      size and order, vertices keep the file's order, OBJ keeps *position* indices (no split at
      uv seams); per-vertex ``uv`` / ``normals`` are kept only when no vertex has two of them.
      OpenSubdiv ``t`` tag lines in OBJ become creases, corners and raw tags.
    * ASCII PLY is parsed here (polygons kept); binary PLY and STL go through
      ``trimesh.load(..., process=False)``. Binary PLY must hold triangles only.
    * STL is a triangle soup: bit-identical positions are merged, in order of first appearance
      (``weld=False`` keeps the soup).
    * ``save`` writes OBJ (tags, uv, normals), OFF (positions and polygons), ASCII PLY (positions,
      normals, uv, polygons) and binary STL (fan-triangulated).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.mesh import Mesh, pack_polygons
from jaxrtg.mesh.obj import read_obj, write_obj

FORMATS = ("obj", "off", "ply", "stl")


def _format(path: Path, format: str | None) -> str:
    fmt = (format or path.suffix.lstrip(".")).lower()
    if fmt not in FORMATS:
        raise InputError(f"{path}: unsupported mesh format {fmt!r}; use one of {', '.join(FORMATS)}")
    return fmt


def _mesh(vertices, polys, name, **kw) -> Mesh:
    faces, sizes = pack_polygons(polys)
    uniform = len(sizes) == 0 or bool(np.all(sizes == sizes[0]))
    return Mesh(vertices=vertices, faces=faces, face_sizes=None if uniform else sizes, name=name, **kw)


def _check_range(path, polys, nv):
    flat = [i for p in polys for i in p]
    if flat and (min(flat) < 0 or max(flat) >= nv):
        bad = next(f for f, p in enumerate(polys) if min(p) < 0 or max(p) >= nv)
        raise InputError(f"{path}: face {bad} indexes a vertex outside [0, {nv})")


def read_off(path: Path) -> Mesh:
    """OFF / COFF / NOFF: positions (extra columns ignored), polygon faces as stored."""
    tokens_by_line = [ln.split("#", 1)[0].split() for ln in Path(path).read_text(errors="replace").splitlines()]
    lines = [t for t in tokens_by_line if t]
    if not lines or not lines[0][0].upper().endswith("OFF"):
        raise InputError(f"{path}: not an OFF file (first line must be 'OFF')")
    head = lines[0][1:] if len(lines[0]) > 1 else lines[1]
    body = lines[1:] if len(lines[0]) > 1 else lines[2:]
    try:
        nv, nf = int(head[0]), int(head[1])
        verts = np.array([[float(x) for x in ln[:3]] for ln in body[:nv]])
        polys = []
        for ln in body[nv:nv + nf]:
            n = int(ln[0])
            polys.append([int(x) for x in ln[1:1 + n]])
            if len(polys[-1]) != n or n < 3:
                raise ValueError(f"face {len(polys) - 1} declares {n} corners, has {len(polys[-1])}")
    except (ValueError, IndexError) as e:
        raise InputError(f"{path}: malformed OFF ({e})") from None
    if len(verts) != nv or len(polys) != nf:
        raise InputError(f"{path}: OFF header says {nv} vertices and {nf} faces, file has "
                         f"{len(verts)} and {len(polys)}")
    _check_range(path, polys, nv)
    return _mesh(verts.reshape(-1, 3), polys, Path(path).stem)


def write_off(path: Path, mesh: Mesh) -> None:
    out = ["OFF", f"{mesh.num_vertices} {mesh.num_faces} 0"]
    out += ["%r %r %r" % tuple(p) for p in mesh.vertices.tolist()]
    out += [" ".join(map(str, [len(p)] + p.tolist())) for p in mesh.polygons()]
    Path(path).write_text("\n".join(out) + "\n")


def _ply_header(path: Path) -> tuple[str, list, int]:
    """(format, [(element, count, [(prop name, is_list)])], header bytes)."""
    raw = Path(path).read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise InputError(f"{path}: not a PLY file")
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements = "", []
    for line in header:
        tok = line.split()
        if tok[:1] == ["format"]:
            fmt = tok[1]
        elif tok[:1] == ["element"]:
            elements.append((tok[1], int(tok[2]), []))
        elif tok[:1] == ["property"] and elements:
            elements[-1][2].append((tok[-1], tok[1] == "list"))
    return fmt, elements, end + len(b"end_header")


def read_ply(path: Path) -> Mesh:
    fmt, elements, start = _ply_header(path)
    if fmt != "ascii":
        nf = sum(c for e, c, _ in elements if e == "face")
        tm = _trimesh_load(path)
        if len(tm.faces) != nf:
            raise InputError(f"{path}: binary PLY with non-triangle faces is not supported "
                             f"(write it as ASCII PLY, OBJ or OFF)")
        return Mesh(vertices=np.asarray(tm.vertices, np.float64), faces=np.asarray(tm.faces),
                    name=Path(path).stem)
    lines = [ln.split() for ln in Path(path).read_bytes()[start:].decode().splitlines()]
    lines = [t for t in lines if t]
    verts, polys, attrs, row = None, [], {}, 0
    try:
        for name, count, props in elements:
            block = lines[row:row + count]
            row += count
            if name == "vertex":
                cols = {p: i for i, (p, is_list) in enumerate(props) if not is_list}
                table = np.array([[float(x) for x in ln[:len(props)]] for ln in block]).reshape(count, len(props))
                verts = table[:, [cols["x"], cols["y"], cols["z"]]]
                if all(k in cols for k in ("nx", "ny", "nz")):
                    attrs["normals"] = table[:, [cols["nx"], cols["ny"], cols["nz"]]]
                for u, v in (("s", "t"), ("u", "v"), ("texture_u", "texture_v")):
                    if u in cols and v in cols:
                        attrs["uv"] = table[:, [cols[u], cols[v]]]
            elif name == "face":
                # The vertex index list is the first property (the PLY convention).
                polys = [[int(x) for x in ln[1:1 + int(ln[0])]] for ln in block]
    except (ValueError, KeyError, IndexError) as e:
        raise InputError(f"{path}: malformed ASCII PLY ({e!r})") from None
    if verts is None:
        raise InputError(f"{path}: PLY has no vertex element")
    _check_range(path, polys, len(verts))
    return _mesh(verts, polys, Path(path).stem, **attrs)


def write_ply(path: Path, mesh: Mesh) -> None:
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if mesh.normals is not None else []) \
        + (["s", "t"] if mesh.uv is not None else [])
    cols = [mesh.vertices] + [a for a in (mesh.normals, mesh.uv) if a is not None]
    table = np.concatenate(cols, axis=1)
    out = ["ply", "format ascii 1.0", f"comment {mesh.name}: written by jaxrtg",
           f"element vertex {mesh.num_vertices}"] + [f"property double {p}" for p in props]
    out += [f"element face {mesh.num_faces}", "property list uchar int vertex_indices", "end_header"]
    out += [" ".join(repr(x) for x in r) for r in table.tolist()]
    out += [" ".join(map(str, [len(p)] + p.tolist())) for p in mesh.polygons()]
    Path(path).write_text("\n".join(out) + "\n")


def _trimesh_load(path: Path):
    import trimesh

    try:
        return trimesh.load(str(path), process=False, force="mesh")
    except Exception as e:  # trimesh raises assorted types for corrupt files
        raise InputError(f"{path}: trimesh cannot read it ({type(e).__name__}: {e})") from None


def read_stl(path: Path, *, weld: bool = True) -> Mesh:
    tm = _trimesh_load(path)
    v, f = np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64)
    if weld and len(v):
        _, first, inverse = np.unique(v, axis=0, return_index=True, return_inverse=True)
        rank = np.empty(len(first), np.int64)
        rank[np.argsort(first)] = np.arange(len(first))  # first-appearance order
        v, f = v[np.sort(first)], rank[inverse.reshape(-1)][f]
    return Mesh(vertices=v, faces=f, name=Path(path).stem)


def write_stl(path: Path, mesh: Mesh) -> None:
    import trimesh

    tri = mesh.triangulated()
    trimesh.Trimesh(vertices=tri.vertices, faces=tri.faces, process=False).export(str(path), file_type="stl")


def load(path, *, format: str | None = None, weld: bool = True) -> Mesh:
    """Read a mesh file, keeping quads and polygons, vertex order and OpenSubdiv tags.

    Args:
        path: ``.obj``, ``.off``, ``.ply`` or ``.stl`` file.
        format: override the format taken from the suffix.
        weld: STL only: merge bit-identical positions (first-appearance order).

    Returns:
        :class:`Mesh` named after the file stem.

    Raises:
        InputError: missing file, unknown format, or a malformed file (message names the line
            or element).

    Example:
        >>> import tempfile, pathlib
        >>> from jaxrtg.mesh import cube
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "cube.obj"
        >>> save(p, cube())
        >>> load(p).faces.shape
        (6, 4)
    """
    path = Path(path)
    fmt = _format(path, format)
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not a mesh file")
    if not path.is_file():
        raise InputError(f"{path}: no such mesh file")
    if fmt == "obj":
        return read_obj(path)
    if fmt == "off":
        return read_off(path)
    if fmt == "ply":
        return read_ply(path)
    return read_stl(path, weld=weld)


def check_writable(path) -> Path:
    """Raise :class:`InputError` unless ``path`` names a file that can be created or replaced:
    its folder exists and is writable, and the path is not a directory. Called before any work
    by writers and commands, so nothing is computed for an output that cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory; give a file name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise InputError(f"{path}: not writable")
    return path


def save(path, mesh: Mesh, *, format: str | None = None) -> None:
    """Write ``mesh`` (a :class:`Mesh`) to ``path`` (str or Path; format from the suffix unless
    ``format`` is given). OBJ keeps everything (tags included), OFF positions and polygons, PLY
    positions, normals, uv and polygons, STL fan-triangulated positions only.

    Raises:
        InputError: unknown format, a missing or unwritable folder, a directory as ``path``
            (checked before anything is written).
    """
    path = Path(path)
    fmt = _format(path, format)
    check_writable(path)
    {"obj": write_obj, "off": write_off, "ply": write_ply, "stl": write_stl}[fmt](path, mesh)
