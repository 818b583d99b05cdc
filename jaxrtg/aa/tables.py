"""Host precompute of what the deferred stages need from a Scene: its material table and mip pyramids.

Built once per scene (:func:`scene_tables`, cached per Scene object), then passed to the jitted
stages as a pytree of arrays: scenes with the same number of materials and texture sizes share
their compiled programs (a material table baked into the program as constants, as before, made
every new Scene object, e.g. one per animation frame, compile the shading stages again).
"""

from __future__ import annotations

import dataclasses
import weakref

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.shading import TABLE_KEYS, check_table, lookup_arrays
from jaxrtg.aa.texture import MODES, build_mipmap, represented_footprint, widen_footprint
from jaxrtg.errors import InputError


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneTables:
    """A scene's materials and textures, ready for the jitted stages (a pytree: every array is a
    leaf, so scenes with as many materials and same-sized textures share compiled programs).

    Attributes:
        mips: tuple of :class:`jaxrtg.aa.MipMap`, one per bound texture (texture_id order).
        diffuse, specular, emission: (M, 3) float32 per material; shininess: (M,) float32;
        texture_id: (M,) int32, -1 for untextured materials (``Scene.material_table()``).
        mode: texture filter (static), one of ``jaxrtg.aa.texture.MODES``.
    """

    mips: tuple
    diffuse: jax.Array
    specular: jax.Array
    shininess: jax.Array
    emission: jax.Array
    texture_id: jax.Array
    mode: str = dataclasses.field(default="aniso", metadata=dict(static=True))

    @property
    def num_materials(self) -> int:
        return int(self.shininess.shape[0])

    def arrays(self) -> dict:
        """The material table as {key: array} (``jaxrtg.aa.shading.TABLE_KEYS``)."""
        return {k: getattr(self, k) for k in TABLE_KEYS}

    def lookup(self, material_id, uv, duv_dx, duv_dy):
        """``material_lookup`` with this scene's table, mips and filter (traceable)."""
        return lookup_arrays(self.arrays(), material_id, uv, duv_dx, duv_dy, list(self.mips), mode=self.mode)


_CACHE: dict = {}  # (id(scene), mode) -> (weakref to scene, tables); Scenes are not hashable


def scene_tables(scene, *, mode: str = "aniso") -> SceneTables:
    """Material table and mip pyramids of ``scene``, a ``jaxrtg.scene.Scene`` (host
    precompute), for the texture filter ``mode`` (``"aniso"``, ``"trilinear"``, ...).

    Example:
        >>> from jaxrtg.scene import cornell_box
        >>> t = scene_tables(cornell_box(floor_texture="checker"))
        >>> t.num_materials, len(t.mips), t.mips[0].num_levels
        (5, 1, 9)
    """
    if mode not in MODES:
        raise InputError(f"texture mode must be one of {MODES}, got {mode!r}")
    key = (id(scene), mode)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is scene:
        return hit[1]
    table = scene.material_table()
    mips = tuple(build_mipmap(t) for t in scene.textures())
    check_table(table, mips)
    f32 = lambda k: jnp.asarray(np.asarray(table[k]), jnp.float32)  # noqa: E731
    tables = SceneTables(mips=mips, diffuse=f32("diffuse"), specular=f32("specular"), shininess=f32("shininess"),
                         emission=f32("emission"), texture_id=jnp.asarray(np.asarray(table["texture_id"]), jnp.int32),
                         mode=mode)
    for k in [k for k, (ref, _) in _CACHE.items() if ref() is None]:
        del _CACHE[k]
    _CACHE[key] = (weakref.ref(scene), tables)
    return tables


def texture_flags_of(tables: SceneTables, material_id, uv, duv_dx, duv_dy, offsets, sample, tol) -> jax.Array:
    """(P,) bool texture flags of P pixels, each given by its first textured sample (traceable).

    For each pixel, the texture of that sample is looked up twice: over one sample's footprint and
    over the whole pixel's (re-centred and widened with :func:`jaxrtg.aa.widen_footprint`). Where
    the albedos differ by more than ``tol`` (max over channels), the texture varies inside the
    pixel at a frequency that one filtered lookup reproduces only approximately, so the classifier
    shades those textured samples one by one.

    Args:
        tables: the scene's tables (with at least one mip pyramid).
        material_id: (P,) int32 material of the sample, -1 for a pixel without one (never flagged).
        uv, duv_dx, duv_dy: (P, 2) the sample's uv and its derivatives per pixel.
        offsets: (S, 2) sample offsets in the pixel; sample: (P,) int32 the sample's index.
        tol: threshold on the albedo difference.
    """
    s = offsets.shape[0]
    sw = 1.0 / np.sqrt(s)
    p = material_id.shape[0]
    centroid, spread = represented_footprint(jnp.broadcast_to(offsets, (p, s, 2)), jnp.ones((p, s), bool), sample)
    puv, pdx, pdy = widen_footprint(uv, duv_dx, duv_dy, centroid=centroid, spread=spread, sample_width=sw)
    # Both lookups in one call (one compiled filter loop instead of two).
    both = tables.lookup(jnp.concatenate([material_id, material_id]), jnp.concatenate([uv, puv]),
                         jnp.concatenate([duv_dx * sw, pdx]), jnp.concatenate([duv_dy * sw, pdy])).albedo
    fine, coarse = both[:p], both[p:]
    return (material_id >= 0) & (jnp.max(jnp.abs(fine - coarse), axis=-1) > tol)
