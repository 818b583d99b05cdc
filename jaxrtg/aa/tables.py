"""Host precompute of what the deferred stages need from a Scene: its material table and mip pyramids.

Built once per scene (:func:`scene_tables`, cached per Scene object), then passed to the jitted
stages as a pytree whose material table is static (``material_lookup`` wants NumPy tables).
"""

from __future__ import annotations

import dataclasses
import weakref

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.shading import material_lookup
from jaxrtg.aa.texture import MODES, build_mipmap, represented_footprint, widen_footprint
from jaxrtg.errors import InputError


class _Static:
    """A hashable-by-identity holder for host data used as a static jit argument."""

    __slots__ = ("value", "__weakref__")

    def __init__(self, value):
        self.value = value

    def __hash__(self):
        return id(self)

    def __eq__(self, other):
        return self is other


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneTables:
    """A scene's materials and textures, ready for the jitted stages.

    Attributes:
        mips: tuple of :class:`jaxrtg.aa.MipMap`, one per bound texture (texture_id order).
        table: static holder of ``Scene.material_table()`` (NumPy arrays); read it as
            ``tables.materials``.
        mode: texture filter (static), one of ``jaxrtg.aa.texture.MODES``.
    """

    mips: tuple
    table: _Static = dataclasses.field(metadata=dict(static=True))
    mode: str = dataclasses.field(default="aniso", metadata=dict(static=True))

    @property
    def materials(self) -> dict:
        return self.table.value

    @property
    def num_materials(self) -> int:
        return int(len(self.materials["shininess"]))

    def lookup(self, material_id, uv, duv_dx, duv_dy):
        """``material_lookup`` with this scene's table, mips and filter (traceable)."""
        return material_lookup(self.materials, material_id, uv, duv_dx, duv_dy, list(self.mips), mode=self.mode)


_CACHE: dict = {}  # (id(scene), mode) -> (weakref to scene, tables); Scenes are not hashable


def scene_tables(scene, *, mode: str = "aniso") -> SceneTables:
    """Material table and mip pyramids of a ``jaxrtg.scene.Scene`` (host precompute, cached).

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
    mips = tuple(build_mipmap(t) for t in scene.textures())
    tables = SceneTables(mips=mips, table=_Static(scene.material_table()), mode=mode)
    for k in [k for k, (ref, _) in _CACHE.items() if ref() is None]:
        del _CACHE[k]
    _CACHE[key] = (weakref.ref(scene), tables)
    return tables


def texture_flags(g, tables: SceneTables, *, tol: float) -> jax.Array:
    """(H, W) bool: pixels whose texture has content between the sample and the pixel scale.

    For each pixel, the texture of its first textured sample is looked up twice: over one sample's
    footprint and over the whole pixel's (re-centred and widened with :func:`jaxrtg.aa.widen_footprint`). Where the
    albedos differ by more than ``tol`` (max over channels), the texture varies inside the pixel
    at a frequency that one filtered lookup reproduces only approximately, so the classifier
    shades those textured samples one by one.
    """
    return _texture_flags(jnp.asarray(g.material_id), jnp.asarray(g.uv, jnp.float32),
                          jnp.asarray(g.duv_dx, jnp.float32), jnp.asarray(g.duv_dy, jnp.float32),
                          jnp.asarray(g.sample_offsets, jnp.float32), jnp.asarray(g.tri_id),
                          tables, jnp.float32(tol))


@jax.jit
def _texture_flags(material_id, uv, duv_dx, duv_dy, offsets, tri_id, tables, tol):
    h, w, s = material_id.shape
    if not tables.mips:
        return jnp.zeros((h, w), bool)
    sw = 1.0 / np.sqrt(s)
    tex_of = jnp.asarray(np.asarray(tables.materials["texture_id"], np.int32))
    has_tex = (tri_id >= 0) & (tex_of[jnp.clip(material_id, 0, tex_of.shape[0] - 1)] >= 0)
    k = jnp.argmax(has_tex, axis=-1).astype(jnp.int32)  # first textured sample of the pixel
    pick = lambda a: jnp.take_along_axis(a, k[:, :, None, None], axis=2)[:, :, 0]  # noqa: E731
    m = jnp.where(jnp.any(has_tex, axis=-1), jnp.take_along_axis(material_id, k[:, :, None], axis=2)[:, :, 0], -1)
    uv0, dx0, dy0 = pick(uv), pick(duv_dx), pick(duv_dy)
    fine = tables.lookup(m, uv0, dx0 * sw, dy0 * sw).albedo
    centroid, spread = represented_footprint(jnp.broadcast_to(offsets, (h, w, s, 2)), jnp.ones((h, w, s), bool), k)
    puv, pdx, pdy = widen_footprint(uv0, dx0, dy0, centroid=centroid, spread=spread, sample_width=sw)
    coarse = tables.lookup(m, puv, pdx, pdy).albedo
    textured = m >= 0
    return textured & (jnp.max(jnp.abs(fine - coarse), axis=-1) > tol)
