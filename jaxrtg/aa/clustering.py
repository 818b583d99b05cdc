"""Discontinuity analysis: group each pixel's samples into clusters that one shading sample can stand for.

Clustering is greedy and per pixel, in sample order: sample 0 leads the first cluster; each later
sample joins the first *leader* it is compatible with, or leads a new cluster. Two samples are
compatible when

- they hit the same primitive and the same material (background samples, ``tri_id < 0``, are
  compatible with each other only);
- their relative depth jump ``|z_a - z_b| / min(z_a, z_b)`` is below ``depth_tol``;
- the angle between their normals is below ``normal_tol_deg``;
- (``specular``) the Blinn–Phong lobe does not change much between their normals:
  ``shininess * (1 - cos angle) < specular_tol`` on materials with a specular colour (the lobe
  ``cos^n`` falls by a factor ``exp(-n (1 - cos))`` for a normal tilt, so this bounds the change of the
  highlight inside the cluster);
- (``texture``) the pixel is not flagged by the texture term: where the texture's content between the
  sample scale and the pixel scale exceeds ``texture_tol`` (see :func:`texture_flags`), textured
  samples are shaded one by one, since one filtered lookup cannot reproduce the box average there;
- (``lights``) the pixel is not flagged by the light term: a point light at distance d from a pixel
  whose samples span r (world units) makes the irradiance ``1/d²`` curve inside the pixel by about
  ``(r/d)²``; pixels with ``(r / d_nearest)² > light_tol`` are shaded sample by sample (one distance
  per pixel and light: a small fraction of the shading cost).

All comparisons are strict, so with every threshold at zero each covered sample is its own cluster
and the adaptive renderer equals SSAA exactly. At most ``GROWN_CLUSTERS`` (4) clusters are grown
per pixel; samples that fit none of them are shaded one by one (conservative: never coarser).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.validate import check_gbuffer
from jaxrtg.errors import InputError

#: Largest spp the packed representative key supports, and the grid (1/OFFSET_GRID pixel) on
#: which sample offsets are compared when picking a representative.
MAX_SAMPLES = 256
OFFSET_GRID = 4096
#: Clusters grown per pixel (loners aside); samples left over are shaded one by one.
GROWN_CLUSTERS = 4

#: Documented defaults of the thresholds (see the module docstring for what each bounds).
DEFAULTS = dict(depth_tol=0.02, normal_tol_deg=25.0, specular_tol=0.25, texture_tol=0.002, light_tol=0.01)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ClusterPlan:
    """Per-pixel clusters of a G-buffer with S samples per pixel.

    Attributes:
        cluster: (H, W, S) int32, the cluster (0 .. K-1 within its pixel) of each sample.
        rep: (H, W, S) int32, for cluster c the sample index of its representative (the member
            nearest the cluster's centroid in L1 distance, the lower index on ties), -1 for unused c >= K.
        count: (H, W, S) int32, samples in cluster c (0 for unused c).
        shade: (H, W, S) bool, cluster c is used and covers geometry (background clusters are not shaded).
        num_clusters: (H, W) int32, K per pixel.
        position: (H, W, S, 3) float32, mean world position of cluster c's samples.
        normal: (H, W, S, 3) float32, sum of cluster c's normals (normalise before use).

    A cluster is shaded once, at its mean position with its mean normal (the geometric analogue
    of the re-centred texture lookup: on a plane the mean position is the position at the
    centroid of the samples, and shading there has no first-order error).
    """

    cluster: jax.Array
    rep: jax.Array
    count: jax.Array
    shade: jax.Array
    num_clusters: jax.Array
    position: jax.Array
    normal: jax.Array

    @property
    def spp(self) -> int:
        return int(self.cluster.shape[-1])

    def histogram(self) -> np.ndarray:
        """(S + 1,) int64: number of pixels with k clusters, k = 0 .. S."""
        return np.bincount(np.asarray(self.num_clusters).ravel(), minlength=self.spp + 1)


def resolve_thresholds(**thresholds) -> dict:
    """Fill defaults and check threshold values (finite or +inf, >= 0).

    Raises:
        InputError: an unknown name or a negative / NaN value.
    """
    unknown = sorted(set(thresholds) - set(DEFAULTS))
    if unknown:
        raise InputError(f"unknown thresholds {unknown}; known: {sorted(DEFAULTS)}")
    out = dict(DEFAULTS, **{k: v for k, v in thresholds.items() if v is not None})
    for k, v in out.items():
        v = float(v)
        if not (v >= 0.0):  # also catches NaN
            raise InputError(f"threshold {k} must be >= 0, got {v}")
        out[k] = v
    return out


def material_flags(materials) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shininess (M,), is_specular (M,) bool, is_textured (M,) bool) of a Scene or material table."""
    table = materials.material_table() if hasattr(materials, "material_table") else materials
    shin = np.asarray(table["shininess"], np.float32)
    spec = np.asarray(table["specular"]).max(axis=-1) > 0
    tex = np.asarray(table["texture_id"]) >= 0
    return shin, spec, tex


def _cluster_kernel(tri, mat, depth, position, normal, offsets, shin, spec, textured, texflag, lightflag, *, depth_tol,
                    cos_tol, specular_tol):
    """Greedy leader clustering; all arrays per sample (H, W, S[, c]); returns a ClusterPlan."""
    h, w, s = tri.shape
    nmat = shin.shape[0]
    m = jnp.clip(mat, 0, nmat - 1)
    n = normal / jnp.linalg.norm(normal, axis=-1, keepdims=True).clip(1e-30)
    bg = tri < 0
    n_spec = jnp.where(spec[m], shin[m], 0.0)  # lobe exponent where it matters, else 0
    # Samples of a textured material in a texture-flagged pixel may join nothing.
    loner = (texflag[..., None] & textured[m] | lightflag[..., None]) & ~bg
    idx = jnp.arange(s, dtype=jnp.int32)

    def compatible(k):
        """(H, W, S) bool: sample k[y, x] of each pixel is compatible with each of its samples j."""
        pick = lambda a: jnp.take_along_axis(  # noqa: E731
            a, k.reshape(h, w, 1, *([1] * (a.ndim - 3))), axis=2)
        tk, mk, zk, nk, bk = pick(tri), pick(mat), pick(depth), pick(n), pick(bg)
        same = (tri == tk) & ((mat == mk) | bg)
        zmin = jnp.minimum(depth, zk)
        dz = jnp.abs(depth - zk) < depth_tol * jnp.maximum(zmin, 1e-30)
        cos = jnp.clip(jnp.sum(n * nk, axis=-1), -1.0, 1.0)
        geo = cos > cos_tol
        lobe = n_spec * (1.0 - cos) < specular_tol
        lobe = lobe | (n_spec == 0.0)
        ok = dz & geo & lobe & ~loner & ~pick(loner)
        return same & (bk | ok) & (bg == bk)

    # The greedy rule in sample order ("join the first compatible leader, else lead") equals
    # growing one cluster at a time: the first unassigned sample leads, every unassigned sample
    # compatible with it joins (compatibility is symmetric). Loners lead themselves up front; after
    # GROWN_CLUSTERS rounds the samples still unassigned are shaded alone (never coarser than the
    # rule, and a pixel that needs more clusters is close to needing all of them); background samples
    # form one cluster up front. The cost is
    # a fixed few passes over the samples instead of S.
    def body(_, state):
        lead_of, free = state
        active = jnp.any(free, axis=-1)
        k = jnp.argmax(free, axis=-1).astype(jnp.int32)
        join = free & (compatible(k) | (idx == k[..., None])) & active[..., None]
        return jnp.where(join, k[..., None], lead_of), free & ~join

    first_bg = jnp.argmax(bg, axis=-1).astype(jnp.int32)[..., None]  # background: one cluster
    lead_of = jnp.where(loner, idx, jnp.where(bg, first_bg, -1))
    lead_of, free = jax.lax.fori_loop(0, min(GROWN_CLUSTERS, s), body, (lead_of, lead_of < 0))
    lead_of = jnp.where(free, idx, lead_of)
    leader = lead_of == idx
    # Leaders are numbered in sample order: cluster id = rank of the leader among leaders.
    rank = jnp.cumsum(leader, axis=-1, dtype=jnp.int32) - 1
    cluster = jnp.take_along_axis(rank, lead_of, axis=-1)
    num = jnp.sum(leader, axis=-1, dtype=jnp.int32)
    # Per cluster: size, and as representative the member nearest the cluster's centroid (shading
    # varies smoothly inside a cluster, so the central sample has the smallest first-order error).
    pix = (jnp.arange(h * w, dtype=jnp.int32) * s).reshape(h, w, 1)
    slot = (pix + cluster).ravel()
    count = jnp.zeros(h * w * s, jnp.int32).at[slot].add(1).reshape(h, w, s)
    # Exact integer arithmetic (offsets on a 1/4096 grid, L1 distance to the centroid scaled by
    # the cluster size), so that the symmetric ties of regular patterns break the same way on
    # every backend (float distances differ in the last bit with or without FMA contraction).
    q = jnp.round(offsets * OFFSET_GRID).astype(jnp.int32)
    qs = jnp.broadcast_to(q, (h, w, s, 2))
    qsum = jnp.zeros((h * w * s, 2), jnp.int32).at[slot].add(qs.reshape(-1, 2)).reshape(h, w, s, 2)
    mine = jnp.take_along_axis(qsum, cluster[..., None], axis=2)
    k = jnp.take_along_axis(count, cluster, axis=2)[..., None]
    dist = jnp.sum(jnp.abs(k * qs - mine), axis=-1)
    key = dist * MAX_SAMPLES + idx.astype(jnp.int32)  # ties go to the lower sample index
    best = jnp.full(h * w * s, jnp.iinfo(jnp.int32).max, jnp.int32).at[slot].min(key.ravel()).reshape(h, w, s)
    rep = jnp.where(count > 0, best % MAX_SAMPLES, -1)
    rep_bg = jnp.take_along_axis(bg, jnp.maximum(rep, 0), axis=-1)
    shade = (rep >= 0) & ~rep_bg
    psum = jnp.zeros((h * w * s, 3), position.dtype).at[slot].add(position.reshape(-1, 3))
    # Raw (unit) normals, not the renormalised ``n``: a one-sample cluster then holds exactly the
    # G-buffer normal, and shades bit-identically to SSAA.
    nsum = jnp.zeros((h * w * s, 3), normal.dtype).at[slot].add(normal.reshape(-1, 3))
    k = jnp.maximum(count, 1)[..., None].astype(position.dtype)
    return ClusterPlan(cluster=cluster, rep=rep, count=count, shade=shade,
                       position=psum.reshape(h, w, s, 3) / k, normal=nsum.reshape(h, w, s, 3),
                       num_clusters=num)


_cluster_jit = jax.jit(_cluster_kernel)


@jax.jit
def _light_flags(tri, position, light_pos, point, tol):
    """(H, W) bool: pixels where a point light is close relative to the pixel's world extent."""
    p0 = position[:, :, 0]
    same = (tri == tri[:, :, :1]) & (tri >= 0)
    r2 = jnp.max(jnp.where(same, jnp.sum((position - p0[:, :, None]) ** 2, axis=-1), 0.0), axis=-1)
    d2 = jnp.sum((p0[:, :, None, :] - light_pos) ** 2, axis=-1)
    d2min = jnp.min(jnp.where(point, d2, jnp.inf), axis=-1)
    return (tri[:, :, 0] >= 0) & (r2 > tol * d2min)


def classify(g, *, materials=None, depth_tol: float | None = None, normal_tol_deg: float | None = None,
             specular: bool = True, texture: bool = True, specular_tol: float | None = None,
             texture_tol: float | None = None, light_tol: float | None = None, textures=None,
             lights=None, validate: bool = True) -> ClusterPlan:
    """Cluster each pixel's samples (see the module docstring for the rule).

    Args:
        g: a G-buffer (``jaxrtg.raster.SceneGBuffer`` or any object with its fields).
        materials: a ``Scene`` or its ``material_table()``; needed by the specular and texture
            terms (without it both are off).
        depth_tol: relative depth jump that splits a cluster (default 0.02).
        normal_tol_deg: normal angle in degrees that splits a cluster (default 25).
        specular: use the specular-lobe term (``shininess * (1 - cos) < specular_tol``, default 0.25).
        texture: use the texture term (band contrast > ``texture_tol``, default 0.002); needs
            ``textures`` (:func:`jaxrtg.aa.scene_tables`), otherwise it is off.
        light_tol: light term threshold on ``(r / d)²`` (default 0.01); needs ``lights`` (a
            ``LightArrays``), otherwise it is off.
        validate: check shapes and values eagerly (NaN normals ...).

    Returns:
        A :class:`ClusterPlan`.

    Raises:
        InputError: malformed G-buffer, NaN normals, negative thresholds.

    Example:
        >>> from jaxrtg.scene import cornell_box
        >>> from jaxrtg.raster import gbuffer
        >>> scene = cornell_box(width=16, height=12)
        >>> plan = classify(gbuffer(scene, spp=4), materials=scene)
        >>> plan.cluster.shape, int(plan.histogram().sum())
        ((12, 16, 4), 192)
    """
    th = resolve_thresholds(depth_tol=depth_tol, normal_tol_deg=normal_tol_deg,
                            specular_tol=specular_tol, texture_tol=texture_tol, light_tol=light_tol)
    h, w, s = check_gbuffer(g, values=validate)
    if materials is None:
        nmat = int(np.max(np.asarray(g.material_id), initial=0)) + 1
        shin, spec, textured = np.zeros(nmat, np.float32), np.zeros(nmat, bool), np.zeros(nmat, bool)
    else:
        shin, spec, textured = material_flags(materials)
    if not specular:
        spec = np.zeros_like(spec)
    if texture and textures is not None and th["texture_tol"] != math.inf:
        from jaxrtg.aa.tables import texture_flags

        texflag = texture_flags(g, textures, tol=th["texture_tol"])
    else:
        texflag = jnp.zeros((h, w), bool)
    point = None if lights is None else ~np.asarray(lights.directional, bool)
    if point is not None and point.any() and th["light_tol"] != math.inf:
        lightflag = _light_flags(jnp.asarray(g.tri_id, jnp.int32), jnp.asarray(g.position, jnp.float32),
                                 jnp.asarray(lights.positions, jnp.float32), jnp.asarray(point),
                                 jnp.float32(th["light_tol"]))
    else:
        lightflag = jnp.zeros((h, w), bool)
    cos_tol = math.cos(math.radians(min(th["normal_tol_deg"], 180.0)))
    if th["normal_tol_deg"] > 180.0:
        cos_tol = -2.0  # every angle is below the threshold
    return _cluster_jit(jnp.asarray(g.tri_id, jnp.int32), jnp.asarray(g.material_id, jnp.int32),
                        jnp.asarray(g.depth, jnp.float32), jnp.asarray(g.position, jnp.float32),
                        jnp.asarray(g.normal, jnp.float32),
                        jnp.asarray(g.sample_offsets, jnp.float32), jnp.asarray(shin),
                        jnp.asarray(spec), jnp.asarray(textured), texflag, lightflag,
                        depth_tol=jnp.float32(th["depth_tol"]), cos_tol=jnp.float32(cos_tol),
                        specular_tol=jnp.float32(th["specular_tol"]))
