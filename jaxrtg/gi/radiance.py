"""Node radiance for point-based GI: what every surfel and every tree node sends out.

- :func:`surfel_radiance`: each surfel's outgoing diffuse radiance, direct light through the
  cube shadow maps of part 1 times albedo / pi (:func:`~jaxrtg.gi.direct_radiance`).
- :func:`node_radiance`: every node of a ``lod.Tree`` aggregates its subtree, the area-weighted
  mean radiance ``B_node = sum_i A_i B_i / sum_i A_i`` and the total area ``sum_i A_i``, over the
  node's leaf range ``order[first : first + count]`` (Morton order). One jit pass bottom-up:
  leaves sum their surfels, then level by level (deepest first) every inner node adds its two
  children's sums (area and area x radiance; float32 pairwise sums, where a prefix-sum
  difference would lose a leaf's 8 mm^2 against the box's 2e6 mm^2). It reads only the tree's
  topology (``order``, ``first``, ``count``, ``left``, ``right``, ``level_nodes``), which :func:`jaxrtg.lod.refit` keeps, so the same call serves every
  refitted tree, and new radiances (the light moved) need only this pass, not a refit.

Units: radiance W / (unit^2 sr), areas unit^2 (the scene's unit: mm for the Cornell box).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.cubemap import CubeShadowMaps, cube_visibility, light_arrays, shadow_maps
from jaxrtg.gi.direct import direct_radiance

__all__ = ["surfel_radiance", "node_radiance", "directional_node_radiance", "AXES"]

#: the six axis directions of the directional node radiance (+x, -x, +y, -y, +z, -z)
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float32)


def surfel_radiance(scene, s, *, maps: CubeShadowMaps | None = None,
                    shadow_resolution: int = 512) -> jax.Array:
    """Outgoing diffuse radiance (M, 3) float32 of surfels ``s`` lit by ``scene``'s point lights:
    ``albedo / pi · sum_l I_l c_l max(0, n · w_l) / d_l^2 · V_l`` with V from cube shadow maps.

    Args:
        scene: the :class:`~jaxrtg.scene.Scene` whose lights light the surfels.
        s: :class:`~jaxrtg.gi.Surfels` (M) of that scene.
        maps: its :func:`~jaxrtg.gi.shadow_maps` (made here at ``shadow_resolution`` when None).
        shadow_resolution: texels per cube face when ``maps`` is None.
    """
    if maps is None:
        maps = shadow_maps(scene, resolution=shadow_resolution)
    lp, lpow = (jnp.asarray(a, jnp.float32) for a in light_arrays(scene))
    x, n = jnp.asarray(s.position, jnp.float32), jnp.asarray(s.normal, jnp.float32)
    vis = cube_visibility(maps, x, n)
    return direct_radiance(lp, lpow, x, n, jnp.asarray(s.albedo, jnp.float32), vis)


@functools.partial(jax.jit, static_argnames=("offsets",))
def _aggregate(leaf_of, order, left, right, level_nodes, areas, radiance, offsets):
    n = left.shape[0]
    a = areas[order].astype(jnp.float32)
    w = jnp.concatenate([a[:, None] * radiance[order].astype(jnp.float32), a[:, None]], axis=1)
    sums = jax.ops.segment_sum(w, leaf_of, n)  # leaves: their surfels
    for lev in range(len(offsets) - 2, -1, -1):  # deepest level first: children before parents
        ids = level_nodes[offsets[lev]:offsets[lev + 1]]
        kids = jnp.maximum(left[ids], 0), jnp.maximum(right[ids], 0)
        inner = (left[ids] >= 0)[:, None]
        sums = sums.at[ids].set(jnp.where(inner, sums[kids[0]] + sums[kids[1]], sums[ids]))
    total = sums[:, -1]
    return sums[:, :-1] / jnp.maximum(total, 1e-30)[:, None], total


def node_radiance(tree, radiance, areas) -> tuple[jax.Array, jax.Array]:
    """Area-weighted mean radiance of every node of ``tree`` and its total area.

    Args:
        tree: a ``jaxrtg.lod.Tree`` over M surfels (or any :func:`~jaxrtg.lod.refit` of it).
        radiance: (M, C) per-surfel radiance (e.g. :func:`surfel_radiance`), in the surfels'
            own order (the order given to ``lod.build_tree``).
        areas: (M,) surfel areas (unit^2).

    Returns:
        ``(mean, area)``: (N, C) float32 area-weighted mean radiance per node, (N,) float32
        total area per node (N = ``tree.num_nodes``).

    Sums are float32, pairwise up the tree (tested against lod's own aggregation).
    """
    m = int(tree.num_surfels)
    r = jnp.asarray(radiance)
    a = jnp.asarray(areas)
    if r.ndim != 2 or r.shape[0] != m:
        raise InputError(f"node_radiance: radiance must be ({m}, C) for the tree's {m} surfels, "
                         f"got {tuple(r.shape)}")
    if a.shape != (m,):
        raise InputError(f"node_radiance: areas must be ({m},), got {tuple(a.shape)}")
    if isinstance(radiance, np.ndarray) and not np.isfinite(radiance).all():
        bad = int(np.flatnonzero(~np.isfinite(radiance).all(axis=1))[0])
        raise InputError(f"node_radiance: radiance of surfel {bad} is not finite")
    left = np.asarray(tree.left)
    leaves = np.flatnonzero(left < 0)
    leaves = leaves[np.argsort(np.asarray(tree.first)[leaves], kind="stable")]
    leaf_of = np.repeat(leaves, np.asarray(tree.count)[leaves]).astype(np.int32)
    offsets = tuple(int(o) for o in np.asarray(tree.level_offsets))
    return _aggregate(jnp.asarray(leaf_of), jnp.asarray(tree.order), jnp.asarray(left),
                      jnp.asarray(tree.right), jnp.asarray(tree.level_nodes), a, r,
                      offsets=offsets)


def directional_node_radiance(tree, radiance, areas, normals) -> jax.Array:
    """Per node, the radiance it shows towards direction w, on an "ambient cube" basis:
    (N, 6, C + 1) float32 sums over the node's surfels of ``A_i max(0, n_i · e_k) B_i`` (first
    C channels) and of ``A_i max(0, n_i · e_k)`` (the last), for the six axes e_k (:data:`AXES`).
    A node seen from direction w (unit, from the node towards the viewer) shows
    ``L(w) = sum_k c_k W_k / sum_k c_k P_k`` with ``c_k = max(0, w · e_k)``: the projected-area
    weighted mean of its surfels' radiance (exact where w or the normals are axis-aligned), so
    a node holding a bright top and a dim side shows the side's radiance from the side
    (:func:`node_radiance`'s plain mean shows their average from everywhere).

    Args: ``tree``, ``radiance`` (M, C), ``areas`` (M,) as in :func:`node_radiance`;
    ``normals`` (M, 3) the surfels' unit normals.
    """
    n = jnp.asarray(normals, jnp.float32)
    if n.shape != (int(tree.num_surfels), 3):
        raise InputError(f"directional_node_radiance: normals must be ({tree.num_surfels}, 3), "
                         f"got {tuple(n.shape)}")
    r = jnp.asarray(radiance, jnp.float32)
    c = jnp.maximum(n @ jnp.asarray(AXES).T, 0.0)                       # (M, 6)
    feats = jnp.concatenate([(c[:, :, None] * r[:, None, :]).reshape(len(n), -1), c], axis=1)
    a = jnp.asarray(areas, jnp.float32)
    mean, total = node_radiance(tree, feats, a)
    sums = mean * total[:, None]
    k, ch = 6, r.shape[1]
    return jnp.concatenate([sums[:, :k * ch].reshape(-1, k, ch), sums[:, k * ch:, None]], axis=2)


def radiance_towards(directional, node, w):
    """Radiance (P, C) of nodes ``node`` (P,) seen from unit directions ``w`` (P, 3) (from the
    node towards the viewer), from :func:`directional_node_radiance` (traced inside a jit)."""
    c = jnp.maximum(w @ jnp.asarray(AXES).T, 0.0)                       # (P, 6)
    d = directional[node]                                                # (P, 6, C + 1)
    num = jnp.einsum("pk,pkc->pc", c, d[..., :-1])
    den = jnp.einsum("pk,pk->p", c, d[..., -1])
    return num / jnp.maximum(den, 1e-30)[:, None]
