"""The host-side polygon mesh: positions, faces and optional attributes and crease tags.

Pure triangle and pure quad meshes store ``faces`` as a dense (F, 3) or (F, 4) int32 array.
Mixed polygon meshes store (F, kmax) padded with -1 at the end of each row, and ``face_sizes``
gives the size of every face (it is always present, equal to k for pure meshes), so every
consumer can use one code path: corner ``i`` of face ``f`` is valid when ``i < face_sizes[f]``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.corners import beyond_int32, to_int32


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def pack_polygons(polygons) -> tuple[np.ndarray, np.ndarray]:
    """Pack a list of index sequences into ``(faces, face_sizes)``.

    Args:
        polygons: iterable of integer sequences (any lengths >= 1).

    Returns:
        faces: (F, kmax) int32, rows padded with -1 after each face's last corner.
        face_sizes: (F,) int32.

    Example:
        >>> f, s = pack_polygons([[0, 1, 2], [0, 2, 3, 4]])
        >>> f.tolist(), s.tolist()
        ([[0, 1, 2, -1], [0, 2, 3, 4]], [3, 4])
    """
    polys = [np.asarray(p, dtype=np.int64).reshape(-1) for p in polygons]
    sizes = np.array([len(p) for p in polys], dtype=np.int32)
    kmax = int(sizes.max()) if len(sizes) else 3
    faces = np.full((len(polys), kmax), -1, dtype=np.int32)
    for i, p in enumerate(polys):
        faces[i, : len(p)] = p
    return faces, sizes


@dataclasses.dataclass(frozen=True, eq=False)
class Mesh:
    """A polygon mesh on the host (NumPy), immutable.

    Attributes:
        vertices: (V, 3) float64 positions.
        faces: (F, k) int32 corner indices, counter-clockwise seen from outside. For mixed
            polygon meshes (F, kmax) padded with -1 after each face's last corner.
        face_sizes: (F,) int32 corners per face; derived (all k) when not given for a dense
            array. Required when ``faces`` contains -1 padding.
        uv: optional (V, 2) float64 per-vertex texture coordinates.
        normals: optional (V, 3) float64 per-vertex normals.
        creases: (E, 2) int32 vertex pairs of tagged crease edges (empty when none).
        crease_sharpness: (E,) float64 sharpness per crease edge.
        corners: (C,) int32 tagged corner vertices (empty when none).
        corner_sharpness: (C,) float64.
        tags: other raw OpenSubdiv tags, each ``(name, ints, floats, strings)`` with tuples of
            ints, floats and strings, e.g. ``("interpolateboundary", (1,), (), ())``.
        name: for messages and file names.

    Example:
        >>> m = Mesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]])
        >>> m.is_triangle, m.num_vertices, m.num_faces, m.face_sizes.tolist()
        (True, 3, 1, [3])
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_sizes: np.ndarray | None = None
    uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    creases: np.ndarray | None = None
    crease_sharpness: np.ndarray | None = None
    corners: np.ndarray | None = None
    corner_sharpness: np.ndarray | None = None
    tags: tuple = ()
    name: str = "mesh"

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        v = np.asarray(self.vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise InputError(f"mesh {self.name!r}: vertices must be (V, 3), got shape {v.shape}")
        f = np.asarray(self.faces)
        if f.size == 0:
            f = f.reshape(0, f.shape[1] if f.ndim == 2 and f.shape[1] else 3)
        if f.ndim != 2:
            raise InputError(f"mesh {self.name!r}: faces must be (F, k), got shape {f.shape}")
        if f.size and not np.issubdtype(f.dtype, np.integer):
            if not np.all(np.mod(f, 1) == 0):
                raise InputError(f"mesh {self.name!r}: faces must hold integer indices, got {f.dtype}")
        hit = beyond_int32(f)
        if hit is not None:
            (fi, ci), value = hit
            raise InputError(f"mesh {self.name!r}: face {fi} corner {ci} has index "
                             f"{int(value)}, beyond the int32 range")
        f = f.astype(np.int32)
        if self.face_sizes is None:
            if np.any(f < 0):
                raise InputError(
                    f"mesh {self.name!r}: faces contain negative indices (face "
                    f"{int(np.argwhere(f < 0)[0, 0])}); pass face_sizes for -1 padded polygons")
            s = np.full(len(f), f.shape[1], dtype=np.int32)
        else:
            s = to_int32(self.face_sizes, f"mesh {self.name!r}: face_sizes").reshape(-1)
            if s.shape != (len(f),):
                raise InputError(f"mesh {self.name!r}: face_sizes must be ({len(f)},), got {s.shape}")
            if len(s) and (s.min() < 1 or s.max() > f.shape[1]):
                bad = int(np.argwhere((s < 1) | (s > f.shape[1]))[0, 0])
                raise InputError(f"mesh {self.name!r}: face {bad} has size {int(s[bad])} outside "
                                 f"[1, {f.shape[1]}]")
            pad = np.arange(f.shape[1])[None, :] >= s[:, None]
            if np.any(f[pad] != -1):
                bad = int(np.argwhere(np.any(pad & (f != -1), axis=1))[0, 0])
                raise InputError(f"mesh {self.name!r}: face {bad} has entries after its "
                                 f"{int(s[bad])} corners that are not -1 padding")
        put("vertices", _readonly(v))
        put("faces", _readonly(f))
        put("face_sizes", _readonly(s))
        for key, width in (("uv", 2), ("normals", 3)):
            a = getattr(self, key)
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                if a.shape != (len(v), width):
                    raise InputError(f"mesh {self.name!r}: {key} must be ({len(v)}, {width}), "
                                     f"got {a.shape}")
                put(key, _readonly(a))
        for key, skey, shape in (("creases", "crease_sharpness", (-1, 2)),
                                 ("corners", "corner_sharpness", (-1,))):
            idx = np.zeros((0, 2) if shape == (-1, 2) else (0,), np.int32) if getattr(self, key) is None \
                else to_int32(getattr(self, key), f"mesh {self.name!r}: {key}").reshape(shape)
            sharp = np.zeros(len(idx)) if getattr(self, skey) is None \
                else np.asarray(getattr(self, skey), dtype=np.float64).reshape(-1)
            if sharp.shape != (len(idx),):
                raise InputError(f"mesh {self.name!r}: {skey} must be ({len(idx)},), got {sharp.shape}")
            put(key, _readonly(idx))
            put(skey, _readonly(sharp))
        put("tags", tuple(self.tags))

    @classmethod
    def from_polygons(cls, vertices, polygons, **kwargs) -> "Mesh":
        """A mesh from a list of index sequences; dense faces when all have one size.

        Example:
            >>> m = Mesh.from_polygons(np.eye(3), [[0, 1, 2]])
            >>> m.faces.shape
            (1, 3)
        """
        faces, sizes = pack_polygons(polygons)
        if len(sizes) and np.all(sizes == sizes[0]):
            return cls(vertices=vertices, faces=faces, **kwargs)
        return cls(vertices=vertices, faces=faces, face_sizes=sizes, **kwargs)

    @property
    def num_vertices(self) -> int:
        return int(len(self.vertices))

    @property
    def num_faces(self) -> int:
        return int(len(self.faces))

    @property
    def is_triangle(self) -> bool:
        """True when every face is a triangle (and ``faces`` is (F, 3))."""
        return self.faces.shape[1] == 3 and bool(np.all(self.face_sizes == 3))

    @property
    def is_quad(self) -> bool:
        """True when every face is a quad (and ``faces`` is (F, 4))."""
        return self.faces.shape[1] == 4 and bool(np.all(self.face_sizes == 4))

    @property
    def is_polygonal(self) -> bool:
        """True when faces have different sizes (padded representation)."""
        return bool(len(self.face_sizes)) and bool(np.any(self.face_sizes != self.faces.shape[1]))

    def polygons(self) -> list[np.ndarray]:
        """Faces as a list of int32 arrays, one per face, without padding."""
        return [row[:n] for row, n in zip(self.faces, self.face_sizes)]

    def triangulated(self) -> "Mesh":
        """Fan-split every face (corner 0, i, i+1) into triangles; attributes and tags kept.

        Face ``f`` of size n becomes n - 2 consecutive triangles, in face order.

        Example:
            >>> from jaxrtg.mesh import cube
            >>> cube().triangulated().faces.shape
            (12, 3)
        """
        tris = triangle_fans(self.faces, self.face_sizes)
        return dataclasses.replace(self, faces=tris[0], face_sizes=None)

    def replace(self, **changes) -> "Mesh":
        """A copy with some fields replaced (``dataclasses.replace``)."""
        if "faces" in changes and "face_sizes" not in changes:
            changes["face_sizes"] = None
        return dataclasses.replace(self, **changes)


def triangle_fans(faces: np.ndarray, face_sizes: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation (corner 0, i, i+1) of padded polygons.

    Args:
        faces: (F, k) int32, -1 padded when ``face_sizes`` is given.
        face_sizes: (F,) int32 or None (all k).

    Returns:
        triangles: (T, 3) int32, T = sum(face_sizes - 2), in face order.
        parent: (T,) int32 index of the face each triangle came from.
    """
    faces = np.asarray(faces)
    sizes = np.full(len(faces), faces.shape[1]) if face_sizes is None else np.asarray(face_sizes)
    k = faces.shape[1]
    i = np.arange(1, max(k - 1, 1))
    valid = i[None, :] < (sizes[:, None] - 1)
    fi, ci = np.nonzero(valid)
    tris = np.stack([faces[fi, 0], faces[fi, i[ci]], faces[fi, i[ci] + 1]], axis=1)
    return tris.astype(np.int32), fi.astype(np.int32)
