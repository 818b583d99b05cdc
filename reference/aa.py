"""NumPy reference of adaptive supersampling (``jaxrtg.aa.classify`` / ``render`` / ``fxaa``).

Written to be read: one pixel at a time, one cluster at a time, float64 shading through
``reference.aa_shade``. :func:`render` has the signature of ``jaxrtg.aa.render``: it rasterizes
with ``reference.raster.gbuffer`` unless given a G-buffer ``g=`` (any object with SceneGBuffer's
fields as arrays); tests feed it the same G-buffer as the JAX path to compare shading and
clustering alone.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from jaxrtg.errors import InputError
from reference import aa_shade
from reference import raster as raster_ref

METHODS = ("ssaa", "single", "msaa", "fxaa", "adaptive")

DEFAULTS = dict(depth_tol=0.02, normal_tol_deg=25.0, specular_tol=0.25, texture_tol=0.002, light_tol=0.01)
MAX_SAMPLES = 256
OFFSET_GRID = 4096
GROWN_CLUSTERS = 4


def _np(g, name):
    return np.asarray(getattr(g, name))


def texture_flags(g, table, mipmaps, *, tol, mode="aniso"):
    """(H, W) bool: the first textured sample's albedo over one sample's footprint vs over the pixel
    differs by > tol."""
    tri, mat = _np(g, "tri_id"), _np(g, "material_id")
    h, w, s = tri.shape
    off = _np(g, "sample_offsets").astype(np.float64)
    sw = 1.0 / math.sqrt(s)
    flags = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            textured = [k for k in range(s) if tri[y, x, k] >= 0 and table["texture_id"][mat[y, x, k]] >= 0]
            if not textured:
                continue
            k = textured[0]  # the pixel's first textured sample
            m = int(mat[y, x, k])
            uv, dx, dy = (_np(g, f)[y, x, k].astype(np.float64) for f in ("uv", "duv_dx", "duv_dy"))
            fine = aa_shade.material_lookup(table, np.array([m]), uv[None], dx[None] * sw, dy[None] * sw,
                                            mipmaps, mode=mode)[0][0]
            centroid, spread = off.mean(axis=0) - off[k], off.std(axis=0)
            puv, pdx, pdy = aa_shade.widen_footprint(uv, dx, dy, centroid=centroid, spread=spread, sample_width=sw)
            coarse = aa_shade.material_lookup(table, np.array([m]), puv[None], pdx[None], pdy[None],
                                              mipmaps, mode=mode)[0][0]
            flags[y, x] = np.max(np.abs(fine - coarse)) > tol
    return flags


def light_flags(g, lights, *, tol):
    """(H, W) bool: (r / d_nearest)² > tol, r the pixel's extent over samples of sample 0's primitive."""
    tri, pos = _np(g, "tri_id"), _np(g, "position").astype(np.float64)
    h, w, s = tri.shape
    point = ~np.asarray(lights.directional, bool)
    lp = np.asarray(lights.positions, np.float64)[point]
    flags = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            if tri[y, x, 0] < 0 or len(lp) == 0:
                continue
            p0 = pos[y, x, 0]
            r2 = max(float(np.sum((pos[y, x, k] - p0) ** 2)) for k in range(s) if tri[y, x, k] == tri[y, x, 0])
            d2 = min(float(np.sum((q - p0) ** 2)) for q in lp)
            flags[y, x] = r2 > tol * d2
    return flags


def classify(g, *, materials=None, depth_tol=None, normal_tol_deg=None, specular=True, texture=True,
             specular_tol=None, texture_tol=None, light_tol=None, mipmaps=None, texture_mode="aniso",
             lights=None):
    """Greedy per-pixel clusters, as ``jaxrtg.aa.classify``.

    Args:
        g: G-buffer with NumPy-convertible fields.
        materials: ``Scene.material_table()`` (or a Scene); mipmaps: list of level lists / MipMaps.
        (thresholds as in jaxrtg.aa.classify; ``mipmaps`` / ``lights`` enable the texture / light terms.)

    Returns:
        dict of NumPy arrays: cluster, rep, count (H, W, S) int, shade (H, W, S) bool, num_clusters (H, W).
    """
    th = dict(DEFAULTS)
    th.update({k: v for k, v in dict(depth_tol=depth_tol, normal_tol_deg=normal_tol_deg,
                                     specular_tol=specular_tol, texture_tol=texture_tol,
                                     light_tol=light_tol).items() if v is not None})
    tri, mat = _np(g, "tri_id"), _np(g, "material_id")
    depth = _np(g, "depth").astype(np.float64)
    nrm = _np(g, "normal").astype(np.float64)
    off = _np(g, "sample_offsets").astype(np.float64)
    h, w, s = tri.shape
    table = None
    if materials is not None:
        table = materials.material_table() if hasattr(materials, "material_table") else materials
    nmat = len(table["shininess"]) if table is not None else int(max(mat.max(), 0)) + 1
    shin = np.asarray(table["shininess"], np.float64) if table is not None else np.zeros(nmat)
    is_spec = (np.asarray(table["specular"]).max(axis=-1) > 0) if table is not None else np.zeros(nmat, bool)
    textured = (np.asarray(table["texture_id"]) >= 0) if table is not None else np.zeros(nmat, bool)
    if not specular:
        is_spec = np.zeros(nmat, bool)
    texflag = np.zeros((h, w), bool)
    if texture and mipmaps and table is not None and th["texture_tol"] != math.inf:
        texflag = texture_flags(g, table, mipmaps, tol=th["texture_tol"], mode=texture_mode)
    lightflag = np.zeros((h, w), bool)
    if lights is not None and th["light_tol"] != math.inf:
        lightflag = light_flags(g, lights, tol=th["light_tol"])
    ntol = th["normal_tol_deg"]
    cos_tol = -2.0 if ntol > 180 else math.cos(math.radians(ntol))

    out = {k: np.zeros((h, w, s), np.int64) for k in ("cluster", "rep", "count")}
    out["shade"] = np.zeros((h, w, s), bool)
    out["num_clusters"] = np.zeros((h, w), np.int64)
    for y in range(h):
        for x in range(w):
            t, mm, z = tri[y, x], mat[y, x], depth[y, x]
            n = nrm[y, x] / np.maximum(np.linalg.norm(nrm[y, x], axis=-1, keepdims=True), 1e-30)
            mi = np.clip(mm, 0, nmat - 1)

            def loner(k):
                return t[k] >= 0 and (bool(lightflag[y, x]) or (bool(texflag[y, x]) and bool(textured[mi[k]])))

            def compatible(k, j):
                if (t[k] < 0) != (t[j] < 0) or t[k] != t[j]:
                    return False
                if t[k] < 0:
                    return True
                if mm[k] != mm[j]:
                    return False
                if not abs(z[k] - z[j]) < th["depth_tol"] * max(min(z[k], z[j]), 1e-30):
                    return False
                cos = float(np.clip(np.dot(n[k], n[j]), -1, 1))
                if not cos > cos_tol:
                    return False
                lobe = shin[mi[j]] if is_spec[mi[j]] else 0.0
                if lobe != 0.0 and not lobe * (1 - cos) < th["specular_tol"]:
                    return False
                return not (loner(k) or loner(j))

            # Greedy in sample order: join the first compatible grown leader, else lead a new one
            # while fewer than GROWN_CLUSTERS have been grown, else stand alone (loners always do).
            leaders, grown, cluster = [], [], np.zeros(s, np.int64)
            for k in range(s):
                if t[k] < 0:  # background samples form one cluster, led by the first of them
                    first = next(j for j in range(s) if t[j] < 0)
                    if first < k:
                        cluster[k] = cluster[first]
                        continue
                for j in grown if t[k] >= 0 else ():
                    if compatible(k, j):
                        cluster[k] = leaders.index(j)
                        break
                else:
                    cluster[k] = len(leaders)
                    leaders.append(k)
                    if t[k] >= 0 and not loner(k) and len(grown) < GROWN_CLUSTERS:
                        grown.append(k)
            out["cluster"][y, x] = cluster
            out["num_clusters"][y, x] = len(leaders)
            out["rep"][y, x] = -1
            for c in range(len(leaders)):
                members = np.flatnonzero(cluster == c)
                # The representative is the member nearest the centroid in L1 distance, computed
                # exactly on a 1/4096 grid (k * o - sum o, integers) so that ties break identically.
                q = np.round(off.astype(np.float32) * OFFSET_GRID).astype(np.int64)
                k = len(members)
                dist = np.abs(k * q[members] - q[members].sum(axis=0)).sum(axis=-1)
                rep = int(members[np.lexsort((members, dist))[0]])
                out["rep"][y, x, c] = rep
                out["count"][y, x, c] = len(members)
                out["shade"][y, x, c] = t[rep] >= 0
    return out


def _shade_one(g, y, x, rep, members, table, mipmaps, lights, eye, model, mode):
    """Radiance of sample ``rep`` of pixel (y, x) standing for ``members`` (list of sample indices)."""
    off = _np(g, "sample_offsets").astype(np.float64)
    s = off.shape[0]
    centroid = off[members].mean(axis=0) - off[rep]
    spread = off[members].std(axis=0)
    get = lambda k: _np(g, k)[y, x, rep].astype(np.float64)  # noqa: E731
    uv, dx, dy = aa_shade.widen_footprint(get("uv"), get("duv_dx"), get("duv_dy"), centroid=centroid,
                                          spread=spread, sample_width=1.0 / math.sqrt(s))
    m = int(_np(g, "material_id")[y, x, rep])
    albedo, spec, shin, emission, _ = aa_shade.material_lookup(table, np.array([m]), uv[None], dx[None], dy[None],
                                                                 mipmaps, mode=mode)
    # Shaded at the cluster's mean position with its mean normal (see jaxrtg.aa.ClusterPlan).
    p = _np(g, "position")[y, x, members].astype(np.float64).mean(axis=0)
    n = _np(g, "normal")[y, x, members].astype(np.float64).sum(axis=0)
    n = n / max(np.linalg.norm(n), 1e-30)
    if np.dot(n, eye - p) < 0:
        n = -n  # two-sided
    return aa_shade.shade(p[None], n[None], eye, albedo, spec, shin, lights, model=model, emission=emission)[0]


def pack(lights) -> SimpleNamespace:
    """PointLight / DirectionalLight objects -> positions, colors (x intensity), directional (as pack_lights)."""
    pos, col, dirl = [], [], []
    for light in lights:
        directional = hasattr(light, "direction")
        pos.append(-np.asarray(light.direction, np.float64) if directional else np.asarray(light.position, np.float64))
        col.append(np.asarray(light.color, np.float64) * light.intensity)
        dirl.append(directional)
    return SimpleNamespace(positions=np.reshape(pos, (-1, 3)), colors=np.reshape(col, (-1, 3)),
                           directional=np.asarray(dirl, bool))


def render(scene, camera=None, lights=None, *, spp: int = 16, method: str = "adaptive", pattern: str = "rotated",
           model: str = "blinn_phong", texture_mode: str = "aniso", specular: bool = True, texture: bool = True,
           capacity=None, capacity_multiplier: float = 1.25, strict: bool = True, retry: bool = True,
           background=(0.0, 0.0, 0.0), g=None, progress=None, **thresholds):
    """(image (H, W, 3) float64, stats) per pixel: the twin of ``jaxrtg.aa.render``, same arguments.

    Methods: ``ssaa``/``single`` shade every sample of the G-buffer over its own footprint
    (``single`` rasterizes 1 sample per pixel on the ``grid`` pattern); ``msaa`` clusters by
    primitive only; ``adaptive`` uses :func:`classify`; ``fxaa`` is :func:`fxaa` of the
    ``single`` result. Without ``g`` the scene is rasterized by ``reference.raster.gbuffer``.
    ``capacity``, ``capacity_multiplier``, ``strict`` and ``retry`` are accepted so that a call
    works on either twin; the reference has no fixed-capacity list (nothing can overflow).
    ``progress``, a callable, gets each stage's name as the stage starts, as in the fast path:
    ``"raster"`` (without ``g``), ``"classify"`` (``msaa``, ``adaptive``), ``"shade"`` (the
    per-pixel loop, which also box-filters: there is no separate ``"resolve"``), ``"post"`` (``fxaa``).

    ``stats`` holds ``method``, ``spp``, ``shaded_samples``, ``total_samples``,
    ``shaded_fraction``, ``shaded_per_pixel`` (H, W) and ``cluster_histogram`` (spp + 1,), as
    ``jaxrtg.aa.RenderStats``.
    """
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {METHODS}")
    unknown = sorted(set(thresholds) - set(DEFAULTS))
    if unknown:
        raise InputError(f"unknown thresholds {unknown}; known: {sorted(DEFAULTS)}")
    camera = scene.camera if camera is None else camera
    if camera is None:
        raise InputError(f"scene {scene.name!r} has no camera; pass one")
    step = progress if progress is not None else (lambda name: None)
    one = method in ("single", "fxaa")
    given = g is not None
    if not given:
        step("raster")
        g = raster_ref.gbuffer(scene, camera, spp=1 if one else spp, pattern="grid" if one else pattern)
    table = scene.material_table()
    mipmaps = [aa_shade.build_mipmap(t) for t in scene.textures()]
    if lights is None:
        lights = scene.lights
    if not hasattr(lights, "directional"):
        lights = pack(lights)
    eye = np.asarray(camera.eye, np.float64)
    tri = _np(g, "tri_id")
    h, w, s = tri.shape
    bg = np.broadcast_to(np.asarray(background, np.float64), (3,))
    if method in ("ssaa", "single", "fxaa"):
        plan = dict(cluster=np.broadcast_to(np.arange(s), (h, w, s)), rep=np.broadcast_to(np.arange(s), (h, w, s)),
                    num_clusters=np.full((h, w), s))
        plan["shade"] = tri >= 0
        per_pixel = np.full((h, w), s)
    elif method == "msaa":
        step("classify")
        plan = classify(g, materials=table, depth_tol=math.inf, normal_tol_deg=math.inf, specular=False,
                        texture=False)
    else:
        step("classify")
        plan = classify(g, materials=table, specular=specular, texture=texture, mipmaps=mipmaps,
                        texture_mode=texture_mode, lights=lights, **thresholds)
    if method in ("msaa", "adaptive"):
        per_pixel = plan["shade"].sum(axis=-1)
    step("shade")
    img = np.zeros((h, w, 3))
    for y in range(h):
        for x in range(w):
            cluster = plan["cluster"][y, x]
            colours = {}
            for c in np.unique(cluster):
                members = list(np.flatnonzero(cluster == c))
                rep = int(plan["rep"][y, x, c])
                colours[c] = (_shade_one(g, y, x, rep, members, table, mipmaps, lights, eye, model, texture_mode)
                              if plan["shade"][y, x, c] else bg)
            acc = colours[cluster[0]]
            for k in range(1, s):
                acc = acc + colours[cluster[k]]
            img[y, x] = acc / s
    nominal = s if given else spp
    shaded = int(per_pixel.sum())
    stats = SimpleNamespace(method=method, spp=nominal, shaded_samples=shaded, total_samples=h * w * nominal,
                            shaded_fraction=shaded / (h * w * nominal), shaded_per_pixel=per_pixel.astype(np.int32),
                            cluster_histogram=np.bincount(np.asarray(plan["num_clusters"]).ravel(),
                                                          minlength=nominal + 1))
    if method == "fxaa":
        step("post")
        img = fxaa(img)
    return img, stats


# ----------------------------------------------------------------------------- FXAA

_STEPS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0)


def _luma(rgb):
    y = rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114
    return np.sqrt(np.clip(y, 0.0, 1.0))


def _tap(img, x, y):
    """Bilinear tap at continuous pixel coordinates (centres at i + 0.5), edge-clamped."""
    h, w = img.shape[:2]
    fx, fy = x - 0.5, y - 0.5
    x0, y0 = math.floor(fx), math.floor(fy)
    ax, ay = fx - x0, fy - y0
    cx = lambda i: min(max(i, 0), w - 1)  # noqa: E731
    cy = lambda i: min(max(i, 0), h - 1)  # noqa: E731
    top = img[cy(y0), cx(x0)] * (1 - ax) + img[cy(y0), cx(x0 + 1)] * ax
    bot = img[cy(y0 + 1), cx(x0)] * (1 - ax) + img[cy(y0 + 1), cx(x0 + 1)] * ax
    return top * (1 - ay) + bot * ay


def fxaa(rgb, *, edge_threshold=0.166, edge_threshold_min=0.0833, subpix=0.75):
    """FXAA 3.11 quality, one pixel at a time (same constants and steps as jaxrtg.aa.fxaa)."""
    rgb = np.asarray(rgb, np.float64)
    h, w = rgb.shape[:2]
    lum = _luma(rgb)
    L = lambda yy, xx: lum[min(max(yy, 0), h - 1), min(max(xx, 0), w - 1)]  # noqa: E731
    out = rgb.copy()
    for y in range(h):
        for x in range(w):
            m, n, s, e, wv = L(y, x), L(y - 1, x), L(y + 1, x), L(y, x + 1), L(y, x - 1)
            nw, ne, sw, se = L(y - 1, x - 1), L(y - 1, x + 1), L(y + 1, x - 1), L(y + 1, x + 1)
            hi, lo = max(m, n, s, e, wv), min(m, n, s, e, wv)
            rng = hi - lo
            if rng < max(edge_threshold_min, hi * edge_threshold):
                continue
            edge_h = abs(-2 * wv + nw + sw) + 2 * abs(-2 * m + n + s) + abs(-2 * e + ne + se)
            edge_v = abs(-2 * s + sw + se) + 2 * abs(-2 * m + wv + e) + abs(-2 * n + nw + ne)
            horz = edge_h >= edge_v * (1 - 1e-4)  # ties (common, exact) count as horizontal
            subpix_c = min(max(abs(((n + s + e + wv) * 2 + (nw + sw + ne + se)) / 12 - m) / rng, 0.0), 1.0)
            l_n, l_s = (n, s) if horz else (wv, e)
            pair_n = abs(l_n - m) >= abs(l_s - m)
            gradient = max(abs(l_n - m), abs(l_s - m))
            sign = -1.0 if pair_n else 1.0
            l_pair = (l_n if pair_n else l_s) + m
            px, py = x + 0.5, y + 0.5
            bx, by = (px, py + sign * 0.5) if horz else (px + sign * 0.5, py)
            ox, oy = (1.0, 0.0) if horz else (0.0, 1.0)
            scaled = gradient / 4
            mm_neg = m - l_pair / 2 < 0
            nx, ny, qx, qy = bx - ox, by - oy, bx + ox, by + oy
            end_n = _tap(lum, nx, ny) - l_pair / 2
            end_p = _tap(lum, qx, qy) - l_pair / 2
            done_n, done_p = abs(end_n) >= scaled, abs(end_p) >= scaled
            for step in _STEPS[1:]:
                if not done_n:
                    nx, ny = nx - ox * step, ny - oy * step
                    end_n = _tap(lum, nx, ny) - l_pair / 2
                    done_n = abs(end_n) >= scaled
                if not done_p:
                    qx, qy = qx + ox * step, qy + oy * step
                    end_p = _tap(lum, qx, qy) - l_pair / 2
                    done_p = abs(end_p) >= scaled
            dst_n = px - nx if horz else py - ny
            dst_p = qx - px if horz else qy - py
            towards_n = dst_n < dst_p
            good = ((end_n < 0) != mm_neg) if towards_n else ((end_p < 0) != mm_neg)
            offset = (0.5 - min(dst_n, dst_p) / max(dst_n + dst_p, 1e-30)) if good else 0.0
            f = (-2 * subpix_c + 3) * subpix_c * subpix_c
            offset = max(offset, f * f * subpix)
            fx, fy = (px, py + offset * sign) if horz else (px + offset * sign, py)
            out[y, x] = _tap(rgb, fx, fy)
    return out
