"""Point splatting: scatter-min of many points into many small depth maps (imperfect shadow maps)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError

_NO_ID = np.iinfo(np.int32).max


def scatter_min(zbuf, index, depth):
    """The splat's one primitive, for callers inside a jit: ``zbuf`` (n,) with ``depth[k]``
    min-ed into ``zbuf[index[k]]``; indices outside [0, n) are dropped (use n for "none").
    ``splat_points`` is this with the pixel index of each point's map."""
    return zbuf.at[index].min(depth, mode="drop")


@functools.partial(jax.jit, static_argnames=("num_maps", "resolution", "return_ids"))
def _splat(points, depth, map_index, num_maps: int, resolution: int, return_ids: bool):
    r = resolution
    n = num_maps * r * r
    xy = jnp.floor(points)
    ok = (jnp.all((xy >= 0) & (xy < r), axis=-1) & (map_index >= 0) & (map_index < num_maps)
          & jnp.isfinite(depth))
    xi = jnp.clip(xy, 0, r - 1).astype(jnp.int32)
    idx = jnp.where(ok, (map_index.astype(jnp.int32) * r + xi[:, 1]) * r + xi[:, 0], n)
    zbuf = scatter_min(jnp.full((n,), jnp.inf, depth.dtype), idx, depth)
    out = zbuf.reshape(num_maps, r, r)
    if not return_ids:
        return out
    win = zbuf.at[idx].get(mode="fill", fill_value=-jnp.inf) == depth
    ids = jnp.full((n,), _NO_ID, jnp.int32).at[jnp.where(win, idx, n)].min(
        jnp.arange(depth.shape[0], dtype=jnp.int32), mode="drop")
    return out, jnp.where(ids == _NO_ID, -1, ids).reshape(num_maps, r, r)


def splat_points(points, depth, map_index, num_maps: int, resolution: int, *, return_ids: bool = False):
    """Scatter-min of point depths into ``num_maps`` depth maps of ``resolution``^2 pixels.

    Points are given in **continuous pixel coordinates** of their map, (x right, y down) in
    [0, R)^2, the convention of :class:`~jaxrtg.scene.Camera`: point k lands in pixel
    ``floor(points[k])`` of map ``map_index[k]``. Points outside [0, R)^2 are dropped (they are
    off the map); the nearest depth per pixel wins. This is the imperfect-shadow-map primitive:
    every (VPL, surfel) pair is one point.

    Args:
        points: (N, 2) float pixel coordinates.
        depth: (N,) float depth (any monotone distance; smaller wins).
        map_index: (N,) int map of each point, in [0, num_maps).
        num_maps, resolution: output size (static).
        return_ids: also return which point won each pixel (smallest index on exact ties).

    Returns:
        (num_maps, R, R) depth, +inf where no point landed; with ``return_ids`` also
        (num_maps, R, R) int32 point indices, -1 where empty.

    Raises:
        InputError: bad shapes/dtypes, sizes < 1, and (for concrete input) non-finite points
        or depths or a map index outside [0, num_maps).

    Example:
        >>> m = splat_points([[0.5, 0.5], [0.7, 0.2], [3.2, 1.0]], [2.0, 1.0, 5.0], [0, 0, 1], 2, 4)
        >>> float(m[0, 0, 0]), float(m[1, 1, 3]), bool(m[0, 1, 1] == float("inf"))
        (1.0, 5.0, True)
    """
    if isinstance(num_maps, bool) or not isinstance(num_maps, (int, np.integer)) or num_maps < 1:
        raise InputError(f"num_maps must be a positive int, got {num_maps!r}")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 1:
        raise InputError(f"resolution must be a positive int, got {resolution!r}")
    p = points if isinstance(points, jax.Array) else np.asarray(points, np.float32)
    d = depth if isinstance(depth, jax.Array) else np.asarray(depth, np.float32)
    m = map_index if isinstance(map_index, jax.Array) else np.asarray(map_index)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"points must be (N, 2) pixel coordinates, got shape {p.shape}")
    if d.shape != (p.shape[0],):
        raise InputError(f"depth must be ({p.shape[0]},), got shape {d.shape}")
    if m.shape != (p.shape[0],) or not np.issubdtype(m.dtype, np.integer):
        raise InputError(f"map_index must be ({p.shape[0]},) integers, got shape {m.shape} dtype {m.dtype}")
    if not isinstance(p, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(p))):
        bad = int(np.argwhere(~np.isfinite(np.asarray(p)))[0, 0])
        raise InputError(f"point {bad} has non-finite coordinates")
    if not isinstance(d, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(d))):
        bad = int(np.flatnonzero(~np.isfinite(np.asarray(d)))[0])
        raise InputError(f"point {bad} has a non-finite depth")
    if not isinstance(m, jax.core.Tracer) and m.size:
        mm = np.asarray(m)
        if mm.min() < 0 or mm.max() >= num_maps:
            bad = int(np.flatnonzero((mm < 0) | (mm >= num_maps))[0])
            raise InputError(f"point {bad} has map_index {int(mm[bad])} outside [0, {num_maps})")
    return _splat(jnp.asarray(p), jnp.asarray(d), jnp.asarray(m), num_maps=int(num_maps),
                  resolution=int(resolution), return_ids=bool(return_ids))
