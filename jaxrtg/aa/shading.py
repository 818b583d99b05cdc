"""Deferred shading of G-buffer samples under many lights, and per-sample material lookup.

Radiometry (the same in ``reference/aa_shade.py``):

- A point light with ``LightArrays.colors = I`` (radiant intensity × colour, W/sr) at distance d
  gives irradiance ``E = I * max(n·l, 0) / d²``; a directional light gives ``E = I * max(n·l, 0)``.
- Outgoing radiance ``L = ambient * albedo + emission + Σ_lights (f_d + f_s) * E`` with the
  Lambert term ``f_d = albedo / π``. So a white Lambert surface facing a point light head-on at
  distance d returns ``albedo * I / (π d²)``.
- ``"blinn_phong"``: ``f_s = specular * (s + 8) / (8π) * max(n·h, 0)**s`` with shininess s and the
  half vector h = normalize(l + v). The (s + 8)/(8π) factor normalizes the lobe so that the
  reflected energy stays roughly constant as s changes (Akenine-Möller et al., Real-Time
  Rendering), instead of the highlight dimming as it sharpens.
- ``"ggx"``: Cook–Torrance ``f_s = D G F / (4 n·l n·v)`` with the GGX distribution
  ``D = α² / (π ((n·h)² (α² - 1) + 1)²)``, ``α = sqrt(2 / (s + 2))`` (as in
  :class:`jaxrtg.scene.Material`), separable Smith masking ``G = G1(n·l) G1(n·v)``,
  ``G1(x) = 2x / (x + sqrt(α² + (1 - α²) x²))`` and Schlick's Fresnel
  ``F = F0 + (1 - F0)(1 - v·h)⁵`` with F0 = specular. A colour channel with specular = 0 has no
  specular lobe at all (Schlick's grazing term is gated off per channel), so diffuse-only
  materials stay diffuse under both models.
- Lights behind the surface (n·l <= 0) contribute nothing. Normals are taken as given (unit,
  facing the viewer); flipping back-facing normals is the caller's job.

Cost is linear in the number of lights: samples are shaded ``sample_block`` at a time
(``lax.map``) and lights ``light_block`` at a time (``lax.scan``, unrolled up to
``MAX_UNROLLED_BLOCKS`` blocks), so memory stays bounded whatever the batch size and the light count.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.texture import MipMap, sample
from jaxrtg.errors import InputError

MODELS = ("blinn_phong", "ggx")
#: Light blocks up to this many are unrolled in the light loop instead of run as a ``lax.scan`` while
#: loop: on XLA:CPU the loop form costs about twice as much per (sample, light) pair (28 vs 14 ns,
#: 100k samples x 256 lights in blocks of 64); a partial unroll does not help, only none of the loop.
#: More blocks than this (over 1024 lights at the default block) keep the loop, to bound compile time.
MAX_UNROLLED_BLOCKS = 16


def _rank_as(x, other):
    """x with leading unit axes up to other's rank (explicit, so rank-promotion checks pass)."""
    return x.reshape((1,) * (other.ndim - x.ndim) + x.shape) if x.ndim < other.ndim else x


def _unit(x):
    return x * jax.lax.rsqrt(jnp.maximum(jnp.sum(x * x, axis=-1, keepdims=True), jnp.finfo(x.dtype).tiny))


def _lobes(model, ndl, ndh, ndv, vdh, shininess):
    """Scalar specular factors per (sample, light) pair, all (c, B) except ndv, shininess (c, 1).

    Blinn–Phong: f_s = specular * k0. GGX: f_s = F0 * k0 + gate * (1 - F0) * k1 (Schlick split
    into its F0 and grazing parts so that colours enter only through two matrix products).
    """
    if model == "blinn_phong":
        return ((shininess + 8.0) / (8.0 * np.pi) * jnp.power(ndh, shininess),)
    eps = jnp.finfo(ndl.dtype).eps
    a2 = 2.0 / (shininess + 2.0)
    ndl_, ndv_ = jnp.maximum(ndl, eps), jnp.maximum(ndv, eps)
    d = a2 / (np.pi * (ndh * ndh * (a2 - 1.0) + 1.0) ** 2)

    def g1(x):
        return 2.0 * x / (x + jnp.sqrt(a2 + (1.0 - a2) * x * x))

    k0 = d * g1(ndl_) * g1(ndv_) / (4.0 * ndl_ * ndv_)
    return k0, k0 * (1.0 - jnp.clip(vdh, 0.0, 1.0)) ** 5


def _check_shade_args(position, normal, eye, albedo, specular, shininess, lights, model, light_block,
                      sample_block):
    if model not in MODELS:
        raise InputError(f"shade: model must be one of {MODELS}, got {model!r}")
    for name, value in (("light_block", light_block), ("sample_block", sample_block)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise InputError(f"shade: {name} must be an integer >= 1, got {value!r}")
    for name, a in (("position", position), ("normal", normal), ("eye", eye), ("albedo", albedo),
                    ("specular", specular)):
        if jnp.shape(a)[-1:] != (3,):
            raise InputError(f"shade: {name} must have shape (..., 3), got {jnp.shape(a)}")
    for attr in ("positions", "colors", "directional"):
        if not hasattr(lights, attr):
            raise InputError(f"shade: lights must be a LightArrays (see jaxrtg.scene.pack_lights), "
                             f"got {type(lights).__name__} without .{attr}")
    count = jnp.shape(lights.positions)[0] if jnp.ndim(lights.positions) else -1
    if (jnp.shape(lights.positions) != (count, 3) or jnp.shape(lights.colors) != (count, 3)
            or jnp.shape(lights.directional) != (count,)):
        raise InputError(f"shade: lights must hold positions (L, 3), colors (L, 3), directional (L,); got "
                         f"{jnp.shape(lights.positions)}, {jnp.shape(lights.colors)}, {jnp.shape(lights.directional)}")
    shapes = [jnp.shape(a)[:-1] for a in (position, normal, eye, albedo, specular)] + [jnp.shape(shininess)]
    try:
        np.broadcast_shapes(*shapes)
    except ValueError:
        raise InputError(f"shade: per-sample inputs do not broadcast: leading shapes {shapes}") from None


def _blocked_lights(lights, block, dtype):
    """Lights padded to a multiple of ``block`` and reshaped (K, block, ...). Padding lights are
    directional with zero colour, so they add exactly 0."""
    dirl = jnp.asarray(lights.directional, bool)
    pos = jnp.asarray(lights.positions, dtype)
    norm = jnp.sqrt(jnp.maximum(jnp.sum(pos * pos, axis=-1, keepdims=True), jnp.finfo(dtype).tiny))
    pos = jnp.where(dirl[:, None], pos / norm, pos)
    col = jnp.asarray(lights.colors, dtype)
    count = pos.shape[0]
    pad = (-count) % block
    if pad:
        pos = jnp.concatenate([pos, jnp.tile(jnp.asarray([[0.0, 0.0, 1.0]], dtype), (pad, 1))])
        col = jnp.concatenate([col, jnp.zeros((pad, 3), dtype)])
        dirl = jnp.concatenate([dirl, jnp.ones((pad,), bool)])
    k = pos.shape[0] // block
    return pos.reshape(k, block, 3), col.reshape(k, block, 3), dirl.reshape(k, block)


def shade(position, normal, eye, albedo, specular, shininess, lights, *, model: str = "blinn_phong",
          ambient=0.0, emission=None, light_block: int = 64, sample_block: int = 16384) -> jax.Array:
    """Radiance leaving each sample towards the eye (see the module docstring for the model).

    Args:
        position: (..., 3) world positions of the samples.
        normal: (..., 3) unit shading normals.
        eye: (3,) camera position, or (..., 3) per-sample eye points (for given view directions
            pass ``position + view_dir``).
        albedo: (..., 3) diffuse albedo (linear RGB).
        specular: (..., 3) specular colour (Blinn–Phong weight, GGX F0).
        shininess: (...,) Blinn–Phong exponent (GGX: ``α = sqrt(2 / (s + 2))``).
        lights: :class:`jaxrtg.scene.LightArrays` (NumPy or JAX arrays); cost is linear in its count.
        model: ``"blinn_phong"`` or ``"ggx"``.
        ambient: scalar or (3,) ambient radiance, multiplied by albedo.
        emission: optional (..., 3) emitted radiance added as is.
        light_block: lights evaluated together per ``lax.scan`` step (static; at most the light
            count, the last block padded with lights that add 0).
        sample_block: samples shaded together per ``lax.map`` step (static); memory is about
            ``10 * sample_block * light_block`` values whatever the batch and light counts.

    Returns:
        (..., 3) radiance in the dtype of position (float32 by default).

    Raises:
        InputError: unknown model, bad light_block, shapes that are not (..., 3) or do not
            broadcast, lights that are not (L, 3)/(L, 3)/(L,).

    Example:
        >>> from jaxrtg.scene import PointLight, pack_lights
        >>> lights = pack_lights([PointLight([0.0, 0.0, 2.0], intensity=np.pi * 4.0)])
        >>> L = shade(jnp.zeros((1, 3)), jnp.array([[0.0, 0.0, 1.0]]), jnp.array([0.0, 0.0, 5.0]),
        ...           jnp.full((1, 3), 0.5), jnp.zeros((1, 3)), jnp.ones(1), lights)
        >>> np.round(np.asarray(L), 4)   # 0.5 * 4π / (π * 2²)
        array([[0.5, 0.5, 0.5]], dtype=float32)
    """
    _check_shade_args(position, normal, eye, albedo, specular, shininess, lights, model, light_block,
                      sample_block)
    position = jnp.asarray(position)
    if not jnp.issubdtype(position.dtype, jnp.floating):
        position = position.astype(jnp.float32)
    dt = position.dtype
    n = jnp.asarray(normal, dt)
    albedo = jnp.asarray(albedo, dt)
    specular = jnp.asarray(specular, dt)
    shininess = jnp.asarray(shininess, dt)
    eye = jnp.asarray(eye, dt)
    v = _unit(_rank_as(eye, position) - _rank_as(position, eye))
    shape = jnp.broadcast_shapes(position.shape, n.shape, v.shape, albedo.shape, specular.shape,
                                 shininess.shape + (3,))
    ambient = jnp.asarray(ambient, dt)
    out = jnp.broadcast_to(_rank_as(ambient, albedo) * _rank_as(albedo, ambient), shape)
    if emission is not None:
        out = out + _rank_as(jnp.asarray(emission, dt), out)
    if lights.positions.shape[0] == 0:
        return out

    flat = [jnp.broadcast_to(x, shape).reshape(-1, 3) for x in (position, n, v, albedo, specular)]
    flat.append(jnp.broadcast_to(shininess, shape[:-1]).reshape(-1, 1))
    count = flat[0].shape[0]
    chunk = max(1, min(int(sample_block), count))
    pad = (-count) % chunk
    chunks = [jnp.pad(x, ((0, pad), (0, 0)), mode="edge").reshape(-1, chunk, x.shape[-1]) for x in flat]
    blocks = _blocked_lights(lights, min(int(light_block), lights.positions.shape[0]), dt)
    radiance = jax.lax.map(lambda c: _shade_chunk(model, blocks, *c), chunks)
    return out + radiance.reshape(-1, 3)[:count].reshape(shape)


def _mm(a, b):
    # Full float32 precision also where matmuls default to TF32 (GPUs).
    return jnp.matmul(a, b, precision=jax.lax.Precision.HIGHEST)


def _shade_chunk(model, blocks, p, n, v, albedo, specular, shininess):
    """Σ_lights (f_d + f_s) E for one chunk of c samples ((c, 3) each, shininess (c, 1)).

    Per (sample, light) pair only scalars are computed, on (c, B) arrays of separate x, y, z
    components; light colours enter through (c, B) @ (B, 3) products, which keeps the inner loop
    free of (c, B, 3) temporaries (4-19x faster on CPU than the vector form, docs/texture_filtering.md).
    """
    px, py, pz = p[:, 0:1], p[:, 1:2], p[:, 2:3]
    nx, ny, nz = n[:, 0:1], n[:, 1:2], n[:, 2:3]
    vx, vy, vz = v[:, 0:1], v[:, 1:2], v[:, 2:3]
    ndv = nx * vx + ny * vy + nz * vz
    tiny = jnp.finfo(p.dtype).tiny

    def step(acc, blk):
        lpos, lcol, ldir = blk  # (B, 3), (B, 3), (B,)
        lpos, ldir = lpos[None], ldir[None]  # explicit (1, B) rows against (c, 1) columns
        dx, dy, dz = lpos[..., 0] - px, lpos[..., 1] - py, lpos[..., 2] - pz
        inv = jax.lax.rsqrt(jnp.maximum(dx * dx + dy * dy + dz * dz, tiny))
        # Directional lights: lpos is the unit direction towards the light, no falloff.
        lx, ly, lz = (jnp.where(ldir, lpos[..., i], d * inv) for i, d in enumerate((dx, dy, dz)))
        atten = jnp.where(ldir, 1.0, inv * inv)
        ndl = jnp.maximum(nx * lx + ny * ly + nz * lz, 0.0)
        e = ndl * atten  # irradiance per unit light colour
        hx, hy, hz = lx + vx, ly + vy, lz + vz
        hinv = jax.lax.rsqrt(jnp.maximum(hx * hx + hy * hy + hz * hz, tiny))
        ndh = jnp.maximum((nx * hx + ny * hy + nz * hz) * hinv, 0.0)
        vdh = (vx * hx + vy * hy + vz * hz) * hinv
        terms = (e,) + tuple(e * k for k in _lobes(model, ndl, ndh, ndv, vdh, shininess))
        return tuple(a + _mm(t, lcol) for a, t in zip(acc, terms)), None

    zeros = jnp.zeros_like(p)
    k = blocks[0].shape[0]
    sums, _ = jax.lax.scan(step, (zeros,) * (2 if model == "blinn_phong" else 3), blocks,
                           unroll=k if k <= MAX_UNROLLED_BLOCKS else 1)
    out = albedo / np.pi * sums[0] + specular * sums[1]
    if model == "ggx":
        # A channel with F0 = 0 has no lobe (elementwise, so no reduction XLA might constant-fold).
        out = out + jnp.where(specular > 0, 1.0 - specular, 0.0) * sums[2]
    return out


class Surface(NamedTuple):
    """Per-sample material values from :func:`material_lookup` (all (..., k) in the uv dtype).

    Attributes:
        albedo: (..., 3) diffuse albedo, textured where the material has a texture.
        specular: (..., 3) specular colour.
        shininess: (...,) Blinn–Phong exponent.
        emission: (..., 3) emitted radiance.
        valid: (...,) bool, False for background samples (material id -1); their values are 0.
    """

    albedo: jax.Array
    specular: jax.Array
    shininess: jax.Array
    emission: jax.Array
    valid: jax.Array


TABLE_KEYS = ("diffuse", "specular", "shininess", "emission", "texture_id")


def check_table(table, mipmaps):
    """InputError unless ``table`` has every key of TABLE_KEYS and ``mipmaps`` (MipMaps) cover its
    texture ids."""
    missing = [k for k in TABLE_KEYS if k not in table]
    if missing:
        raise InputError(f"material_lookup: material table lacks {missing} (use Scene.material_table())")
    tid = np.asarray(table["texture_id"])
    needed = int(tid.max()) + 1 if tid.size else 0
    if len(mipmaps) < needed:
        raise InputError(f"material_lookup: materials use texture ids up to {needed - 1} but only "
                         f"{len(mipmaps)} mipmaps were given (build them from Scene.textures())")
    for i, m in enumerate(mipmaps):
        if not isinstance(m, MipMap):
            raise InputError(f"material_lookup: mipmaps[{i}] is {type(m).__name__}, not a MipMap")


def material_lookup(table, material_id, uv, duv_dx, duv_dy, mipmaps, *, mode: str = "aniso",
                    max_aniso: int = 16, wrap: str = "periodic") -> Surface:
    """Look up each sample's material, filtering textured albedo through :func:`sample`.

    Args:
        table: ``Scene.material_table()`` (NumPy arrays; static).
        material_id: (...,) int material index per sample, -1 for background.
        uv, duv_dx, duv_dy: (..., 2) texture coordinates and their per-pixel derivatives (widen
            them with :func:`jaxrtg.aa.widen_footprint` for samples that stand for several).
        mipmaps: ``[build_mipmap(t) for t in scene.textures()]``, in texture_id order.
        mode, max_aniso, wrap: texture filtering options of :func:`sample`.

    Returns:
        :class:`Surface`. Textures with one channel scale all of RGB; with 4 the alpha is ignored.
        Every lookup filters every bound texture and keeps its own (cost ∝ number of textures).

    Raises:
        InputError: a table key is missing, or fewer mipmaps than the materials' texture ids.

    Example:
        >>> from jaxrtg.aa import build_mipmap
        >>> from jaxrtg.scene import cornell_box
        >>> scene = cornell_box(floor_texture="checker")
        >>> mips = [build_mipmap(t) for t in scene.textures()]
        >>> s = material_lookup(scene.material_table(), jnp.array([-1, 0]), jnp.full((2, 2), 0.5),
        ...                     jnp.zeros((2, 2)), jnp.zeros((2, 2)), mips)
        >>> s.albedo.shape, s.valid.tolist()
        ((2, 3), [False, True])
    """
    check_table(table, mipmaps)
    # Arrays in their own precision (float64 under x64), cast to the lookup's dtype in lookup_arrays.
    arrays = {k: jnp.asarray(np.asarray(table[k], np.int32 if k == "texture_id" else None)) for k in TABLE_KEYS}
    used = int(np.max(table["texture_id"], initial=-1)) + 1
    return lookup_arrays(arrays, material_id, uv, duv_dx, duv_dy, mipmaps[:used], mode=mode, max_aniso=max_aniso,
                         wrap=wrap)


def lookup_arrays(arrays: dict, material_id, uv, duv_dx, duv_dy, mipmaps, *, mode: str = "aniso",
                  max_aniso: int = 16, wrap: str = "periodic") -> Surface:
    """:func:`material_lookup` on a table of arrays (traceable: the table may be a jit argument).

    ``arrays`` holds the keys of ``TABLE_KEYS`` as (M, 3) / (M,) arrays; every mip map in
    ``mipmaps`` is filtered (pass only those the materials use); nothing is checked.
    """
    uv = jnp.asarray(uv)
    dt = uv.dtype if jnp.issubdtype(uv.dtype, jnp.floating) else jnp.float32
    mid = jnp.asarray(material_id, jnp.int32)
    valid = mid >= 0
    m = jnp.where(valid, mid, 0)

    def gather(key):
        a = jnp.asarray(arrays[key], dt)
        return jnp.where(valid[..., None] if a.ndim == 2 else valid, jnp.take(a, m, axis=0, mode="clip"), 0.0)

    albedo = gather("diffuse")
    tex_id = jnp.take(jnp.asarray(arrays["texture_id"], jnp.int32), m, mode="clip")
    for k, mip in enumerate(mipmaps):
        texel = sample(mip, uv.astype(dt), duv_dx, duv_dy, mode=mode, max_aniso=max_aniso, wrap=wrap)
        rgb = jnp.broadcast_to(texel[..., :1], texel.shape[:-1] + (3,)) if texel.shape[-1] < 3 else texel[..., :3]
        albedo = jnp.where((tex_id == k)[..., None], albedo * rgb, albedo)
    return Surface(albedo, gather("specular"), gather("shininess"), gather("emission"), valid)
