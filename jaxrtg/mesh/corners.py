"""Shared input handling for the topology functions: faces arrays (or a Mesh) and corners."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError

INT32_MIN, INT32_MAX = (int(x) for x in (np.iinfo(np.int32).min, np.iinfo(np.int32).max))


def beyond_int32(a) -> tuple[tuple[int, ...], int | float] | None:
    """(index, value) of the first entry of ``a`` outside the int32 range, or None.

    ``astype(np.int32)`` wraps such an entry silently (2**32 + 1 becomes 1, and the error, if
    any, then names the wrong element), so every reader of faces and tags checks first.
    """
    a = np.asarray(a)
    if not a.size or a.dtype.kind not in "iuf":
        return None
    big = a > INT32_MAX if a.dtype.kind == "u" else (a > INT32_MAX) | (a < INT32_MIN)
    if not big.any():
        return None
    at = tuple(int(i) for i in np.argwhere(big)[0])
    return at, a[at].item()


def to_int32(a, what: str) -> np.ndarray:
    """``a`` as int32 after checking every entry: InputError naming the first one beyond the
    int32 range, or the array when it holds non-integers (``what`` names it in messages)."""
    a = np.asarray(a)
    if a.size and a.dtype.kind == "f" and not np.all(np.isfinite(a) & (np.mod(a, 1) == 0)):
        raise InputError(f"{what} must hold integers, got {a.dtype} values that are not")
    hit = beyond_int32(a)
    if hit is not None:
        raise InputError(f"{what}{list(hit[0])} = {hit[1]} is beyond the int32 range")
    return a.astype(np.int32)


def _as_faces(faces, face_sizes=None, num_vertices=None) -> tuple[np.ndarray, np.ndarray, int]:
    """(faces (F,k) int32, sizes (F,) int32, V) from an array or a Mesh."""
    if hasattr(faces, "face_sizes") and hasattr(faces, "vertices"):  # a Mesh
        mesh = faces
        return mesh.faces, mesh.face_sizes, mesh.num_vertices if num_vertices is None else num_vertices
    f = np.asarray(faces)
    if f.ndim != 2:
        raise InputError(f"faces must be (F, k), got shape {f.shape}")
    f = to_int32(f, "faces")
    if face_sizes is None:
        s = np.full(len(f), f.shape[1], dtype=np.int32)
    else:
        s = to_int32(face_sizes, "face_sizes").reshape(-1)
        if s.shape != (len(f),):
            raise InputError(f"face_sizes must be ({len(f)},), got {s.shape}")
    valid = np.arange(f.shape[1])[None, :] < s[:, None]
    if np.any(f[valid] < 0):
        bad = int(np.argwhere(valid & (f < 0))[0, 0])
        raise InputError(f"face {bad} has a negative vertex index"
                         + ("" if face_sizes is not None else " (pass face_sizes for -1 padded polygons)"))
    top = int(f[valid].max()) + 1 if valid.any() else 0
    v = top if num_vertices is None else int(num_vertices)
    if v < top:
        raise InputError(f"faces index vertex {top - 1} but num_vertices is {v}")
    return f, s, v


@dataclasses.dataclass(frozen=True)
class _Corners:
    """Every (face, corner) pair, face-major: its vertex and the face's next/previous vertex."""

    face: np.ndarray
    slot: np.ndarray
    vertex: np.ndarray
    next: np.ndarray
    prev: np.ndarray


def _corners(f: np.ndarray, s: np.ndarray) -> _Corners:
    k = f.shape[1]
    fi, si = np.nonzero(np.arange(k)[None, :] < s[:, None])
    nxt = np.where(si + 1 < s[fi], si + 1, 0)
    prv = np.where(si > 0, si - 1, s[fi] - 1)
    return _Corners(fi.astype(np.int64), si.astype(np.int64), f[fi, si].astype(np.int64),
                    f[fi, nxt].astype(np.int64), f[fi, prv].astype(np.int64))


def _is_triangles(f, s) -> bool:
    return f.shape[1] == 3 and bool(np.all(s == 3)) and len(f) > 0


