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
    fine = tables.lookup(material_id, uv, duv_dx * sw, duv_dy * sw).albedo
    p = material_id.shape[0]
    centroid, spread = represented_footprint(jnp.broadcast_to(offsets, (p, s, 2)), jnp.ones((p, s), bool), sample)
    puv, pdx, pdy = widen_footprint(uv, duv_dx, duv_dy, centroid=centroid, spread=spread, sample_width=sw)
    coarse = tables.lookup(material_id, puv, pdx, pdy).albedo
    return (material_id >= 0) & (jnp.max(jnp.abs(fine - coarse), axis=-1) > tol)
