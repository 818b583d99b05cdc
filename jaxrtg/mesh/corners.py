"""Shared input handling for the topology functions: faces arrays (or a Mesh) and corners."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError


def _as_faces(faces, face_sizes=None, num_vertices=None) -> tuple[np.ndarray, np.ndarray, int]:
    """(faces (F,k) int32, sizes (F,) int32, V) from an array or a Mesh."""
    if hasattr(faces, "face_sizes") and hasattr(faces, "vertices"):  # a Mesh
        mesh = faces
        return mesh.faces, mesh.face_sizes, mesh.num_vertices if num_vertices is None else num_vertices
    f = np.asarray(faces)
    if f.ndim != 2:
        raise InputError(f"faces must be (F, k), got shape {f.shape}")
    f = f.astype(np.int32)
    if face_sizes is None:
        s = np.full(len(f), f.shape[1], dtype=np.int32)
    else:
        s = np.asarray(face_sizes).astype(np.int32).reshape(-1)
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


