"""Wavefront OBJ reading and writing, with OpenSubdiv tag lines.

trimesh triangulates OBJ polygons and splits vertices at uv/normal seams, so OBJ is parsed here:
faces keep their polygons and their *position* indices, vertex order is the file's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.mesh import Mesh, pack_polygons


def parse_tag(tokens: list[str], *, where: str) -> tuple[str, tuple, tuple, tuple]:
    """Parse an OpenSubdiv tag ``t name nints/nfloats/nstrings ints... floats... strings...``.

    Args:
        tokens: the line split on whitespace, without the leading ``t``.
        where: ``"file:line"`` for error messages.

    Returns:
        ``(name, ints, floats, strings)`` with tuples of int, float and str.
    """
    try:
        name, counts = tokens[0], tokens[1]
        ni, nf, ns = (int(x) for x in counts.split("/"))
        args = tokens[2:]
        if len(args) < ni + nf + ns:
            raise ValueError("too few arguments")
        ints = tuple(int(x) for x in args[:ni])
        floats = tuple(float(x) for x in args[ni:ni + nf])
        strings = tuple(args[ni + nf:ni + nf + ns])
    except (IndexError, ValueError) as e:
        raise InputError(f"{where}: malformed tag line 't {' '.join(tokens)}' ({e})") from None
    return name, ints, floats, strings


def split_tags(tags, *, where: str) -> dict:
    """Turn raw tags into Mesh fields: ``crease`` chains become creases (one sharpness for all
    edges of the chain or one per edge), ``corner`` lists become corners; the rest stay raw."""
    creases, crease_s, corners, corner_s, other = [], [], [], [], []
    for name, ints, floats, strings in tags:
        if name == "crease":
            n_edges = len(ints) - 1
            if n_edges < 1 or len(floats) not in (1, n_edges):
                raise InputError(f"{where}: crease tag needs >= 2 vertices and 1 or {max(n_edges, 1)} "
                                 f"sharpness values, got {len(ints)} and {len(floats)}")
            for i in range(n_edges):
                creases.append((ints[i], ints[i + 1]))
                crease_s.append(floats[0] if len(floats) == 1 else floats[i])
        elif name == "corner":
            if len(ints) < 1 or len(floats) not in (1, len(ints)):
                raise InputError(f"{where}: corner tag needs 1 or {len(ints)} sharpness values, "
                                 f"got {len(floats)}")
            for i, v in enumerate(ints):
                corners.append(v)
                corner_s.append(floats[0] if len(floats) == 1 else floats[i])
        else:
            other.append((name, ints, floats, strings))
    return dict(creases=np.array(creases, np.int32).reshape(-1, 2), crease_sharpness=np.array(crease_s),
                corners=np.array(corners, np.int32), corner_sharpness=np.array(corner_s), tags=tuple(other))


def _per_vertex(corner_pos: np.ndarray, corner_attr: np.ndarray, values: list, nv: int):
    """Per-vertex attribute when every corner of a vertex uses the same attribute index."""
    if not values or len(corner_attr) == 0 or np.any(corner_attr < 0):
        return None
    table = np.full(nv, -1, np.int64)
    table[corner_pos] = corner_attr
    if np.any(table[corner_pos] != corner_attr):  # a vertex with two uv (a seam)
        return None
    vals = np.asarray(values, np.float64)
    if np.any(table >= len(vals)):
        return None
    out = np.zeros((nv, vals.shape[1]))
    used = table >= 0
    out[used] = vals[table[used]]
    return out


def _index(token: str, count: int, *, where: str, kind: str) -> int:
    i = int(token)
    if i == 0:  # OBJ indices are 1-based (or negative, counting back); 0 names no element
        raise InputError(f"{where}: {kind} index 0 is invalid (OBJ indices start at 1)")
    i = i - 1 if i > 0 else count + i  # negative counts back from the last one
    if i < 0:  # forward references are checked once the whole file is read
        raise InputError(f"{where}: {kind} index {token} out of range (have {count})")
    return i


# values per record: (fewest, most); `v` may carry w or an RGB colour after x y z
_ARITY = {"v": (3, 7), "vt": (1, 3), "vn": (3, 3)}


def _floats(tok: list[str], *, where: str) -> list[float]:
    lo, hi = _ARITY[tok[0]]
    n = len(tok) - 1
    if not lo <= n <= hi:
        want = f"{lo}" if lo == hi else f"{lo} to {hi}"
        raise InputError(f"{where}: '{tok[0]}' line has {n} values (need {want})")
    values = [float(x) for x in tok[1:]]
    if not all(np.isfinite(values)):
        raise InputError(f"{where}: '{tok[0]}' line has a NaN or infinite value")
    return values


def _logical_lines(text: str):
    """(first line number, line) with backslash continuations joined."""
    start, parts = None, []
    for lineno, line in enumerate(text.splitlines(), 1):
        if start is None:
            start = lineno
        if line.endswith("\\"):
            parts.append(line[:-1])
            continue
        parts.append(line)
        yield start, " ".join(parts)
        start, parts = None, []
    if parts:
        yield start, " ".join(parts)


@dataclasses.dataclass
class ObjRecords:
    """The records of an OBJ file, 0-based, as stored: the one OBJ scanner of the project.

    ``faces[i]`` is a list of (position, uv, normal) index triples (-1 where absent);
    ``face_material[i]`` is the ``usemtl`` name in force for face i ("" before any);
    ``face_lines[i]`` the line it was read from.
    """

    positions: list
    uvs: list
    normals: list
    faces: list
    face_material: list
    mtllibs: list
    tags: list
    face_lines: list = dataclasses.field(default_factory=list)  # line number of each face


def scan_obj(path: Path) -> ObjRecords:
    """Scan an OBJ's ``v``/``vt``/``vn``/``f``/``usemtl``/``mtllib``/``t`` lines (others ignored),
    raising :class:`InputError` with ``file:line`` for anything malformed or out of range: a
    record with too few or too many values, a value that is not a finite number, index 0, a face
    with fewer than 3 corners, a file with no vertices or no faces."""
    rec = ObjRecords([], [], [], [], [], [], [])
    material = ""
    for lineno, line in _logical_lines(Path(path).read_text(errors="replace")):
        tok = line.split("#", 1)[0].split()
        if not tok:
            continue
        where, head = f"{path}:{lineno}", tok[0]
        try:
            if head == "v":
                rec.positions.append(_floats(tok, where=where)[:3])
            elif head == "vt":
                rec.uvs.append((_floats(tok, where=where) + [0.0])[:2])
            elif head == "vn":
                rec.normals.append(_floats(tok, where=where))
            elif head == "f":
                corners = []
                for corner in tok[1:]:
                    parts = corner.split("/")
                    if len(parts) > 3 or not parts[0]:
                        raise InputError(f"{where}: malformed face corner {corner!r}")
                    corners.append((
                        _index(parts[0], len(rec.positions), where=where, kind="v"),
                        _index(parts[1], len(rec.uvs), where=where, kind="vt") if len(parts) > 1 and parts[1] else -1,
                        _index(parts[2], len(rec.normals), where=where, kind="vn") if len(parts) > 2 and parts[2] else -1,
                    ))
                if len(corners) < 3:
                    raise InputError(f"{where}: face with {len(corners)} corners (need >= 3)")
                rec.faces.append(corners)
                rec.face_material.append(material)
                rec.face_lines.append(lineno)
            elif head == "usemtl":
                material = " ".join(tok[1:])
            elif head == "mtllib":
                rec.mtllibs.append(" ".join(tok[1:]))
            elif head == "t":
                rec.tags.append(parse_tag(tok[1:], where=where))
        except ValueError as e:
            if isinstance(e, InputError):
                raise
            raise InputError(f"{where}: cannot parse '{line.strip()}' ({e})") from None
    if not rec.positions:
        raise InputError(f"{path}: no vertices ('v' lines)")
    if not rec.faces:
        raise InputError(f"{path}: no faces ('f' lines; is the file truncated?)")
    return rec


def check_forward_references(path: Path, rec: ObjRecords) -> None:
    """Faces may name vertices, uvs and normals defined later in the file; once it is read, each
    index must exist. The message names the face's line and the 1-based index as written."""
    counts = (("vertex", len(rec.positions)), ("uv", len(rec.uvs)), ("normal", len(rec.normals)))
    for face, lineno in zip(rec.faces, rec.face_lines):
        for corner in face:
            for (what, count), i in zip(counts, corner):
                if i >= count:
                    raise InputError(f"{path}:{lineno}: face uses {what} {i + 1} but the file has {count}")


def read_obj(path: Path) -> Mesh:
    """Read an OBJ: polygons as stored (position indices), per-vertex uv/normals when there are
    no seams (else None), OpenSubdiv ``t`` tags. ``o``/``g``/``usemtl``/``l`` lines are ignored."""
    rec = scan_obj(path)
    nv = len(rec.positions)
    polys = [[c[0] for c in face] for face in rec.faces]
    flat = np.array([i for p in polys for i in p], np.int64)
    check_forward_references(path, rec)
    faces, sizes = pack_polygons(polys)
    uv_idx = np.array([c[1] for face in rec.faces for c in face], np.int64)
    vn_idx = np.array([c[2] for face in rec.faces for c in face], np.int64)
    uv = _per_vertex(flat, uv_idx, rec.uvs, nv)
    normals = _per_vertex(flat, vn_idx, rec.normals, nv)
    uniform = len(sizes) == 0 or bool(np.all(sizes == sizes[0]))
    return Mesh(vertices=np.array(rec.positions), faces=faces, face_sizes=None if uniform else sizes, uv=uv,
                normals=normals, name=Path(path).stem, **split_tags(rec.tags, where=str(path)))


def _tag_lines(mesh: Mesh) -> list[str]:
    lines = [f"t crease 2/1/0 {a} {b} {s!r}" for (a, b), s in zip(mesh.creases.tolist(), mesh.crease_sharpness.tolist())]
    lines += [f"t corner 1/1/0 {v} {s!r}" for v, s in zip(mesh.corners.tolist(), mesh.corner_sharpness.tolist())]
    for name, ints, floats, strings in mesh.tags:
        args = [str(int(x)) for x in ints] + [repr(float(x)) for x in floats] + [str(x) for x in strings]
        lines.append(f"t {name} {len(ints)}/{len(floats)}/{len(strings)} " + " ".join(args))
    return lines


def write_obj(path: Path, mesh: Mesh) -> None:
    """Write an OBJ with full float64 precision; uv/normals share the position index."""
    out = [f"# {mesh.name}: written by jaxrtg", f"o {mesh.name}"]
    out += ["v %r %r %r" % tuple(p) for p in mesh.vertices.tolist()]
    if mesh.uv is not None:
        out += ["vt %r %r" % tuple(t) for t in mesh.uv.tolist()]
    if mesh.normals is not None:
        out += ["vn %r %r %r" % tuple(n) for n in mesh.normals.tolist()]
    fmt = {(False, False): "{0}", (True, False): "{0}/{0}", (False, True): "{0}//{0}",
           (True, True): "{0}/{0}/{0}"}[(mesh.uv is not None, mesh.normals is not None)]
    out += ["f " + " ".join(fmt.format(i + 1) for i in poly.tolist()) for poly in mesh.polygons()]
    out += _tag_lines(mesh)
    Path(path).write_text("\n".join(out) + "\n")
