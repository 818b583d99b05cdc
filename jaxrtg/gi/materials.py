"""Diffuse albedo of a scene's surfaces: the material's colour times its texture at uv."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["AlbedoTable", "albedo_table", "albedo_at"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class AlbedoTable:
    """A scene's diffuse albedo as arrays: ``diffuse`` (M, 3) float32 per material,
    ``texture_id`` (M,) int32 (-1 untextured), ``textures`` a tuple of (H, W, 3) float32 linear
    textures (row 0 at the top)."""

    diffuse: jax.Array
    texture_id: jax.Array
    textures: tuple


def albedo_table(scene) -> AlbedoTable:
    """The :class:`AlbedoTable` of a :class:`~jaxrtg.scene.Scene` (specular terms ignored)."""
    mats = scene.material_table()
    texs = []
    for t in scene.textures():
        t = np.asarray(t, np.float32)
        texs.append(t[..., :3] if t.shape[2] >= 3 else np.repeat(t[..., :1], 3, axis=2))
    return AlbedoTable(jnp.asarray(mats["diffuse"], jnp.float32),
                       jnp.asarray(mats["texture_id"], jnp.int32),
                       tuple(jnp.asarray(t) for t in texs))


def _bilinear(tex, uv):
    """Bilinear lookup with repeat of (H, W, 3) at uv (..., 2) (OBJ: v up, texel centres at
    (i + 0.5) / W)."""
    h, w = tex.shape[:2]
    x = uv[..., 0] * w - 0.5
    y = (1.0 - uv[..., 1]) * h - 0.5
    x0, y0 = jnp.floor(x), jnp.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    xi = [jnp.mod(x0, w).astype(jnp.int32), jnp.mod(x0 + 1, w).astype(jnp.int32)]
    yi = [jnp.mod(y0, h).astype(jnp.int32), jnp.mod(y0 + 1, h).astype(jnp.int32)]
    return ((1 - fy) * ((1 - fx) * tex[yi[0], xi[0]] + fx * tex[yi[0], xi[1]])
            + fy * ((1 - fx) * tex[yi[1], xi[0]] + fx * tex[yi[1], xi[1]]))


def albedo_at(table: AlbedoTable, material, uv):
    """Albedo (..., 3) float32 at points of ``material`` (...,) int32 (-1: none, gives 0) and
    texture coordinates ``uv`` (..., 2). Traceable."""
    m = jnp.maximum(material, 0)
    out = table.diffuse[m]
    tid = table.texture_id[m]
    for t, tex in enumerate(table.textures):
        out = jnp.where((tid == t)[..., None], out * _bilinear(tex, uv), out)
    return jnp.where((material >= 0)[..., None], out, 0.0)
