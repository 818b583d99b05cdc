"""Views for many-view cuts: hemispherical (paraboloid maps) and pinhole, with their pixel angle."""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass

import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError

__all__ = ["Views", "round_robin"]

_KINDS = ("hemisphere", "pinhole")


@dataclass(frozen=True)
class Views:
    """K views: positions, unit view axes, resolution R and a kind (options keyword-only).

    Args:
        positions: (K, 3) view origins (scene units).
        directions: (K, 3) view axes (normalized here; zero vectors are refused).
        resolution: R, pixels per side of the R x R map (int >= 1).
        kind: ``"hemisphere"`` (paraboloid map, pixel angle 2/R rad, its conservative rim value)
            or ``"pinhole"`` (pixel angle 2 tan(fov/2)/R, square frustum culling).
        fov_y_deg: field of view of pinhole views, degrees in (0, 180).
        up: (K, 3) or (3,) up vectors of pinhole views (frustum orientation); default +y, or +z
            for views looking along y.

    Example:
        >>> v = Views(np.zeros((2, 3)), [[0, 0, 1], [1, 0, 0]], 64)
        >>> float(v.pixel_angle)
        0.03125
    """

    positions: np.ndarray
    directions: np.ndarray
    resolution: int
    _: KW_ONLY
    kind: str = "hemisphere"
    fov_y_deg: float = 60.0
    up: np.ndarray | None = None

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] == 0:
            raise InputError(f"view positions must have shape (K, 3) with K > 0, got {pos.shape}")
        d = np.asarray(self.directions, dtype=np.float64)
        if d.shape != pos.shape:
            raise InputError(f"view directions must have shape {pos.shape}, got {d.shape}")
        for name, arr in (("positions", pos), ("directions", d)):
            bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
            if bad.size:
                raise InputError(f"view {name} has NaN or infinite values at view {int(bad[0])}")
        length = np.linalg.norm(d, axis=1)
        bad = np.flatnonzero(length < 1e-12)
        if bad.size:
            raise InputError(f"view direction {int(bad[0])} is zero: a view needs an axis")
        if self.kind not in _KINDS:
            raise InputError(f"view kind must be one of {_KINDS}, got {self.kind!r}")
        if isinstance(self.resolution, bool) or int(self.resolution) != self.resolution \
                or int(self.resolution) < 1:
            raise InputError(f"view resolution must be an integer >= 1, got {self.resolution}")
        if self.kind == "pinhole" and not 0 < float(self.fov_y_deg) < 180:
            raise InputError(f"fov_y_deg must be in (0, 180), got {self.fov_y_deg}")
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "directions", d / length[:, None])
        object.__setattr__(self, "resolution", int(self.resolution))
        if self.kind == "pinhole":
            up = np.broadcast_to(np.asarray([0.0, 1.0, 0.0] if self.up is None else self.up,
                                            np.float64), pos.shape).copy()
            right = np.cross(self.directions, up)
            degenerate = np.linalg.norm(right, axis=1) < 1e-9
            if self.up is not None and degenerate.any():
                raise InputError(f"view up {int(np.flatnonzero(degenerate)[0])} is parallel to "
                                 "its direction")
            up[degenerate] = [0.0, 0.0, 1.0]
            object.__setattr__(self, "up", up)

    @property
    def num_views(self) -> int:
        return int(self.positions.shape[0])

    def __len__(self) -> int:
        return self.num_views

    @property
    def pixel_angle(self) -> float:
        """delta: the angular size of one pixel in radians."""
        if self.kind == "hemisphere":
            return 2.0 / self.resolution
        return 2.0 * math.tan(math.radians(self.fov_y_deg) / 2) / self.resolution

    def frustum_normals(self) -> np.ndarray:
        """(K, 4, 3) inward unit normals of the side planes of pinhole views (through p)."""
        d = self.directions
        right = np.cross(d, self.up)
        right /= np.linalg.norm(right, axis=1, keepdims=True)
        upv = np.cross(right, d)
        h = math.radians(self.fov_y_deg) / 2
        ch, sh = math.cos(h), math.sin(h)
        return np.stack([ch * d - sh * right, ch * d + sh * right,
                         ch * d - sh * upv, ch * d + sh * upv], axis=1)

    def take(self, indices) -> "Views":
        """The views at ``indices`` (host NumPy index array)."""
        idx = np.asarray(indices)
        return Views(self.positions[idx], self.directions[idx], self.resolution, kind=self.kind,
                     fov_y_deg=self.fov_y_deg, up=None if self.up is None else self.up[idx])

    def arrays(self, dtype=jnp.float32) -> dict:
        """Device arrays for the cut kernels, in ``dtype``: ``pose`` (K, 6) position and axis,
        ``planes`` (K, 12) frustum normals ((K, 0) for hemisphere views)."""
        return {k: jnp.asarray(v, dtype) for k, v in self.arrays_host().items()}

    def arrays_host(self) -> dict:
        """:meth:`arrays` as float64 NumPy arrays."""
        pose = np.concatenate([self.positions, self.directions], axis=1)
        if self.kind == "pinhole":
            planes = self.frustum_normals().reshape(-1, 12)
        else:
            planes = np.zeros((self.num_views, 0))
        return {"pose": pose, "planes": planes}


def round_robin(num_views: int, per_frame: int, frame: int) -> np.ndarray:
    """Indices of the views to update at ``frame`` when ``per_frame`` views are updated each frame
    in turn (wrapping), so every one of the K = ``num_views`` views is refreshed every
    ceil(K / per_frame) frames.

    Example:
        >>> round_robin(5, 2, 2).tolist()
        [4, 0]
    """
    if num_views < 1 or per_frame < 1:
        raise InputError(f"round_robin needs num_views >= 1 and per_frame >= 1, got "
                         f"{num_views}, {per_frame}")
    per_frame = min(per_frame, num_views)
    return (frame * per_frame + np.arange(per_frame)) % num_views
