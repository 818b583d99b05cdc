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

from jaxrtg.aa import cluster_passes as passes
from jaxrtg.aa.validate import check_gbuffer
from jaxrtg.errors import InputError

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
        shaded: () int32, the number of clusters to shade (``shade.sum()``).

    A cluster is shaded once, at the mean position with the mean normal of its samples
    (:func:`jaxrtg.aa.shade_list` averages them from the G-buffer: the geometric analogue of the
    re-centred texture lookup; on a plane the mean position is the position at the centroid of
    the samples, and shading there has no first-order error).
    """

    cluster: jax.Array
    rep: jax.Array
    count: jax.Array
    shade: jax.Array
    num_clusters: jax.Array
    shaded: jax.Array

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
    use_texture = bool(texture and textures is not None and textures.mips and th["texture_tol"] != math.inf)
    point = np.zeros(0, bool) if lights is None else ~np.asarray(lights.directional, bool)
    use_lights = bool(point.any() and th["light_tol"] != math.inf)
    light_pos = np.zeros((0, 3), np.float32) if lights is None else np.asarray(lights.positions, np.float32)
    cos_tol = math.cos(math.radians(min(th["normal_tol_deg"], 180.0)))
    if th["normal_tol_deg"] > 180.0:
        cos_tol = -2.0  # every angle is below the threshold
    tol = passes.Tolerances(jnp.float32(th["depth_tol"]), jnp.float32(cos_tol), jnp.float32(th["specular_tol"]))
    field = lambda name, dtype=jnp.float32: jnp.asarray(getattr(g, name), dtype)  # noqa: E731
    tri, mat, depth, normal = field("tri_id", jnp.int32), field("material_id", jnp.int32), field("depth"), field("normal")
    position = field("position") if use_lights else jnp.zeros((h, w, 1, 3), jnp.float32)
    offsets = field("sample_offsets")
    shin, spec, textured = jnp.asarray(shin), jnp.asarray(spec), jnp.asarray(textured)
    candidate, has_tex, tex_sample, light, n_tex, n_edge = passes.pixel_pass(
        tri, mat, depth, normal, position, shin, spec, textured, jnp.asarray(light_pos), jnp.asarray(point),
        jnp.float32(th["light_tol"]), tol, use_lights=use_lights)
    texflag, simple = jnp.zeros(h * w, bool), candidate
    if use_texture and int(n_tex) > 0:
        texflag, simple, n_edge = passes.texture_pass(
            candidate, has_tex, tex_sample, mat, field("uv"), field("duv_dx"), field("duv_dy"), offsets, textures,
            jnp.float32(th["texture_tol"]), rows=passes.bucket(int(n_tex)))
    cluster, rep, count, shade, num, shaded = passes.edge_pass(
        simple, tri, mat, depth, normal, offsets, shin, spec, textured, texflag, light, tol,
        rows=passes.bucket(int(n_edge)))
    return ClusterPlan(cluster=cluster, rep=rep, count=count, shade=shade, num_clusters=num, shaded=shaded)
