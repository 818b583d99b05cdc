"""Reflective shadow maps (cube RSMs) and VPLs drawn from them.

A cube RSM is a cube shadow map (see :mod:`jaxrtg.gi.cubemap`) whose texels also store what the
light reaches there: world position, unit normal and the **flux** the surface sends back,
``I c · omega_texel · albedo`` (W: the light's power into the texel's solid angle, times the
diffuse reflectance). A texel whose surface faces away from the light stores zero flux. The
sum of all texels' flux is the power the scene reflects once.

:func:`sample_vpls` draws VPLs from the texels by stratified importance sampling of flux, so
the set of VPLs is an unbiased estimate of that one-bounce emission.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.cubemap import _check_resolution, light_arrays, rasterize_cubes, texel_solid_angles
from jaxrtg.gi.materials import albedo_at, albedo_table
from jaxrtg.gi.paraboloid import dot

__all__ = ["RSM", "VPLs", "reflective_shadow_maps", "sample_vpls"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RSM:
    """Cube reflective shadow maps of L point lights, S^2 texels per face.

    Attributes:
        position: (L, 6, S, S, 3) float32 world position of the texel-centre hit (zeros where
            nothing was hit).
        normal: (L, 6, S, S, 3) float32 unit geometric normal there.
        flux: (L, 6, S, S, 3) float32 reflected flux (W), zero where nothing was hit or the
            surface faces away.
    """

    position: jax.Array
    normal: jax.Array
    flux: jax.Array

    @property
    def resolution(self) -> int:
        return int(self.position.shape[2])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class VPLs:
    """N virtual point lights: ``position``, unit ``normal``, ``flux`` (N, 3) float32 (W).

    A VPL at y with normal n_y and flux Phi emits like a small diffuse patch: radiant intensity
    ``Phi / pi · max(0, cos)`` about n_y.
    """

    position: jax.Array
    normal: jax.Array
    flux: jax.Array

    def __len__(self) -> int:
        return int(self.position.shape[0])


@jax.jit
def _rsm_fields(tri, bary, v, f, face_material, uv, table, light_pos, light_power, omega):
    hit = tri >= 0
    t = jnp.maximum(tri, 0)
    corners = v[f[t]]                                       # (B, S, S, 3, 3)
    pos = jnp.einsum("...k,...kc->...c", bary, corners)
    n = jnp.cross(corners[..., 1, :] - corners[..., 0, :], corners[..., 2, :] - corners[..., 0, :])
    n = n / jnp.maximum(jnp.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
    tex_uv = jnp.einsum("...k,...kc->...c", bary, uv[f[t]])
    rho = albedo_at(table, jnp.where(hit, face_material[t], -1), tex_uv)
    num = light_pos.shape[0]
    s = tri.shape[-1]
    shape = (num, 6, s, s)
    pos, n, rho, hit = (a.reshape(shape + a.shape[3:]) for a in (pos, n, rho, hit))
    facing = dot(n, light_pos[:, None, None, None] - pos) > 0
    w = jnp.where(hit & facing, omega, 0.0)[..., None]
    flux = light_power[:, None, None, None] * w * rho
    zero = jnp.zeros_like(pos)
    return RSM(jnp.where(hit[..., None], pos, zero), jnp.where(hit[..., None], n, zero), flux)


def reflective_shadow_maps(scene, *, resolution: int = 128) -> RSM:
    """Cube reflective shadow maps of every point light of ``scene`` (``resolution``^2 texels
    per face), through the one rasterizer.

    Example:
        >>> r = reflective_shadow_maps(jaxrtg.gi.gi_cornell_box(), resolution=64)  # doctest: +SKIP
        >>> r.flux.shape                                                            # doctest: +SKIP
        (1, 6, 64, 64, 3)
    """
    s = _check_resolution(resolution)
    g = rasterize_cubes(scene, s)
    pos, power = light_arrays(scene)
    uv = scene.uv if scene.uv is not None else np.zeros((len(scene.vertices), 2))
    return _rsm_fields(g.tri_id[..., 0], g.bary[..., 0, :],
                       jnp.asarray(scene.vertices, jnp.float32),
                       jnp.asarray(scene.faces), jnp.asarray(scene.face_material),
                       jnp.asarray(uv, jnp.float32), albedo_table(scene),
                       jnp.asarray(pos, jnp.float32), jnp.asarray(power, jnp.float32),
                       jnp.asarray(texel_solid_angles(s), jnp.float32))


def _texels_flat(weight, key, n: int):
    """One stratified inverse CDF over all texels (R, S) in row-major order: (n,) flat texel
    indices and the total weight."""
    w = weight.reshape(-1)
    cdf = jnp.cumsum(w)
    total = cdf[-1]
    u = (jnp.arange(n) + jax.random.uniform(key, (n,), weight.dtype)) / n * total
    return jnp.clip(jnp.searchsorted(cdf, u, side="right"), 0, w.shape[0] - 1), total


def _texels_coherent(weight, key, n: int):
    """Two-step inverse CDF over texel rows (R, S): a row by its weight (stratified u1), then a
    texel of that row by its weight (u2, one of n strata in a fixed random order): (n,) flat
    texel indices and the total weight."""
    rows, s = weight.shape
    row_cdf = jnp.cumsum(jnp.sum(weight, axis=1))
    total = row_cdf[-1]
    k1, k2 = jax.random.split(key)
    u1 = (jnp.arange(n) + jax.random.uniform(k1, (n,), weight.dtype)) / n * total
    r = jnp.clip(jnp.searchsorted(row_cdf, u1, side="right"), 0, rows - 1)
    # u2: the van der Corput radical inverse of the stratum, shifted by one uniform (mod 1):
    # each u2 is uniform on [0, 1) and independent of u1, and (u1, u2) is a Hammersley set,
    # stratified in both dimensions (consecutive strata, i.e. neighbouring rows, get spread
    # texels)
    bits = jnp.arange(n, dtype=jnp.uint32)
    for shift, mask in ((1, 0x55555555), (2, 0x33333333), (4, 0x0F0F0F0F), (8, 0x00FF00FF)):
        bits = ((bits >> shift) & mask) | ((bits & mask) << shift)
    bits = (bits >> 16) | (bits << 16)
    u2 = jnp.mod(bits.astype(weight.dtype) * (1.0 / 4294967296.0)
                 + jax.random.uniform(k2, (), weight.dtype), 1.0)
    col_cdf = jnp.cumsum(weight[r], axis=1)                 # (n, S)
    c = jax.vmap(lambda cdf, u: jnp.searchsorted(cdf, u * cdf[-1], side="right"))(col_cdf, u2)
    return r * s + jnp.clip(c, 0, s - 1), total


@functools.partial(jax.jit, static_argnames=("n", "coherent"))
def _sample(position, normal, flux, key, n: int, coherent: bool):
    """n VPLs from texel rows (R, S, 3), each carrying flux / (n p) (p its texel's probability),
    and their flat texel indices."""
    weight = jnp.mean(flux, axis=-1)                        # (R, S)
    idx, total = (_texels_coherent if coherent else _texels_flat)(weight, key, n)
    p = weight.reshape(-1)[idx] / jnp.maximum(total, 1e-30)
    flat = lambda a: a.reshape(-1, 3)  # noqa: E731
    f = flat(flux)[idx] / (n * jnp.maximum(p, 1e-30))[:, None]
    return VPLs(flat(position)[idx], flat(normal)[idx], jnp.where((p > 0)[:, None], f, 0.0)), idx


def sample_vpls(rsm: RSM, n: int, *, seed: int = 0, coherent: bool = False,
                return_texels: bool = False):
    """Draw ``n`` VPLs from the texels of ``rsm`` by stratified importance sampling of flux.

    Texel t is chosen with probability p_t = w_t / sum(w), w_t its mean flux over RGB. By
    default (``coherent=False``) by one stratified inverse CDF over all texels in row-major
    order (u_i = (i + xi_i) / n): the best stratified set for one frame (the one validated
    against Mitsuba, tests/gi/test_ir.py). With ``coherent=True``, in two
    steps over the texel rows (each cube face's S rows of S texels, faces and lights one after
    another): a row with probability (its w) / sum(w), from n stratified draws
    u1_i = (i + xi_i) / n on the rows' CDF, then a texel of that row with probability
    w_t / (the row's w), from u2_i = (phi(i) + xi') mod 1 (phi the base-2 radical inverse,
    xi' one uniform shift: each u2_i uniform and independent of u1_i, and the draws a
    Hammersley set, stratified in both steps). Each VPL carries
    ``flux_t / (n p_t)``, so the VPL set is an unbiased estimate of the reflected flux (for
    grey albedo every VPL carries exactly sum(w) / n).

    Temporal coherence (``coherent=True``, :class:`~jaxrtg.gi.Renderer`'s frames; the seed is
    kept across frames): with the same seed and a slightly changed RSM (the light moved a
    little) a VPL keeps its row or steps to the next one and moves a little within it, so it
    stays near its previous place. The single inverse CDF does not: a change of the total
    flux by a fraction e moves the draws by up to e times the texel count along that order
    (about a hundred texels for e = 0.1 % at 128^2 texels per face), i.e. across the face.

    Args:
        rsm: :class:`RSM`.
        n: number of VPLs (>= 1).
        seed: random seed (``jax.random.key``).
        coherent: the two-step sampling (VPLs that move a little when the light does).
        return_texels: also return the (n,) int32 flat texel index of each VPL (into the
            (L, 6, S, S) texels, row-major).

    Returns:
        :class:`VPLs` (and texel indices).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"sample_vpls: n must be an integer >= 1, got {n!r}")
    s = rsm.resolution
    rows = lambda a: a.reshape(-1, s, 3)  # noqa: E731
    vpls, idx = _sample(rows(rsm.position), rows(rsm.normal), rows(rsm.flux),
                        jax.random.key(int(seed)), int(n), bool(coherent))
    return (vpls, idx) if return_texels else vpls
