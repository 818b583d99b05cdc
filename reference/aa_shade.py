"""NumPy references for texture filtering and deferred shading (``jaxrtg.aa.texture`` / ``.shade``).

Written to be read: one lookup at a time, one light at a time, float64. Same conventions and
signatures as the JAX path (see the docstrings of ``jaxrtg/aa/texture.py`` and
``jaxrtg/aa/shading.py``); a "mipmap" here is the list of pyramid levels, finest first, as returned
by :func:`build_mipmap` (an object with a ``levels()`` method, such as ``jaxrtg.aa.MipMap``, is
accepted too).
"""

from __future__ import annotations

import math

import numpy as np


# ----------------------------------------------------------------------------- pyramid

def _box_weights(n: int) -> np.ndarray:
    """Row j: how much of input texel i lies under output texel j (of max(1, n // 2)), / its width."""
    m = max(1, n // 2)
    r = n / m
    w = np.zeros((m, n))
    for j in range(m):
        lo, hi = j * r, (j + 1) * r
        for i in range(int(math.floor(lo)), min(n, int(math.ceil(hi)))):
            w[j, i] = max(0.0, min(hi, i + 1) - max(lo, i)) / r
    return w


def build_mipmap(texture) -> list[np.ndarray]:
    """Levels of the box-filtered pyramid, (h_l, w_l, C) float64, down to 1×1."""
    level = np.asarray(texture, np.float64)
    if level.ndim == 2:
        level = level[..., None]
    levels = [level]
    while level.shape[0] > 1 or level.shape[1] > 1:
        wy, wx = _box_weights(level.shape[0]), _box_weights(level.shape[1])
        rows = np.stack([np.tensordot(wy[j], level, axes=(0, 0)) for j in range(wy.shape[0])])
        level = np.stack([np.tensordot(wx[i], rows, axes=(0, 1)) for i in range(wx.shape[0])], axis=1)
        levels.append(level)
    return levels


# ----------------------------------------------------------------------------- lookups

def _as_levels(mip):
    return [np.asarray(lv, np.float64) for lv in (mip.levels() if hasattr(mip, "levels") else mip)]


def _wrap(i: int, n: int, wrap: str) -> int:
    return i % n if wrap == "periodic" else min(max(i, 0), n - 1)


def bilinear(level: np.ndarray, s: float, t: float, wrap: str) -> np.ndarray:
    """Four-tap bilinear lookup at (s, t), texel centres at (x + 0.5) / w."""
    h, w = level.shape[:2]
    x, y = s * w - 0.5, t * h - 0.5
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    out = np.zeros(level.shape[2])
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            out += wy * wx * level[_wrap(y0 + dy, h, wrap), _wrap(x0 + dx, w, wrap)]
    return out


def trilinear(levels, s: float, t: float, lod: float, wrap: str) -> np.ndarray:
    """Blend of bilinear lookups on the two levels around lod (clamped to the pyramid)."""
    lod = min(max(lod, 0.0), len(levels) - 1)
    l0 = int(math.floor(lod))
    l1 = min(l0 + 1, len(levels) - 1)
    frac = lod - l0
    return (1 - frac) * bilinear(levels[l0], s, t, wrap) + frac * bilinear(levels[l1], s, t, wrap)


def _log2(x: float) -> float:
    return math.log2(x) if x > 0 else -math.inf


def sample_one(levels, uv, duv_dx, duv_dy, *, mode="trilinear", max_aniso=16, wrap="periodic"):
    """One filtered lookup; uv, duv_dx, duv_dy are (2,) in OBJ convention (v up)."""
    s, t = float(uv[0]), 1.0 - float(uv[1])
    h, w = levels[0].shape[:2]
    if mode == "nearest":
        return levels[0][_wrap(math.floor(t * h), h, wrap), _wrap(math.floor(s * w), w, wrap)].copy()
    if mode == "bilinear":
        return bilinear(levels[0], s, t, wrap)
    # Pixel steps in level-0 texels; t runs down the image, so dt = -dv.
    jx = np.array([duv_dx[0] * w, -duv_dx[1] * h], np.float64)
    jy = np.array([duv_dy[0] * w, -duv_dy[1] * h], np.float64)
    if mode == "trilinear":
        rho = max(np.linalg.norm(jx), np.linalg.norm(jy))
        return trilinear(levels, s, t, _log2(rho), wrap)
    if mode != "aniso":
        raise ValueError(f"unknown mode {mode!r}")
    # Footprint ellipse: singular values / left singular vectors of J = [jx jy].
    u_vec, sigma, _ = np.linalg.svd(np.stack([jx, jy], axis=1))
    major, minor = sigma[0], sigma[1]
    e = u_vec[:, 0]
    ratio = major / minor if minor > 0 else math.inf
    n = int(min(max(math.ceil(ratio), 1), max_aniso))
    lod = _log2(max(minor, major / n))
    out = np.zeros(levels[0].shape[2])
    for i in range(n):
        offset = ((i + 0.5) / n - 0.5) * major * e  # texels along the major axis
        out += trilinear(levels, s + offset[0] / w, t + offset[1] / h, lod, wrap) / n
    return out


def sample(mip, uv, duv_dx, duv_dy, *, mode="trilinear", max_aniso=16, wrap="periodic"):
    """Filtered lookups for (..., 2) uv and derivatives; returns (..., C) float64."""
    levels = _as_levels(mip)
    uv, duv_dx, duv_dy = np.broadcast_arrays(np.asarray(uv, np.float64), np.asarray(duv_dx, np.float64),
                                             np.asarray(duv_dy, np.float64))
    flat = [a.reshape(-1, 2) for a in (uv, duv_dx, duv_dy)]
    out = [sample_one(levels, flat[0][i], flat[1][i], flat[2][i], mode=mode, max_aniso=max_aniso, wrap=wrap)
           for i in range(flat[0].shape[0])]
    return np.asarray(out).reshape(uv.shape[:-1] + (levels[0].shape[2],))


def widen_footprint(uv, duv_dx, duv_dy, *, centroid, spread, sample_width=1.0):
    """Box of equal mean and variance over the represented samples (see jaxrtg.aa.widen_footprint)."""
    uv, duv_dx, duv_dy = (np.asarray(a, np.float64) for a in (uv, duv_dx, duv_dy))
    centroid, spread = np.asarray(centroid, np.float64), np.asarray(spread, np.float64)
    width = np.sqrt(sample_width ** 2 + 12.0 * spread ** 2)
    return (uv + duv_dx * centroid[..., :1] + duv_dy * centroid[..., 1:],
            duv_dx * width[..., :1], duv_dy * width[..., 1:])


# ----------------------------------------------------------------------------- shading

def _normalize(x):
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), np.finfo(np.float64).tiny)


def specular_brdf(model, n, l, v, specular, shininess):
    """f_s for one light over a batch: n, l, v, specular (N, 3), shininess (N,) -> (N, 3)."""
    h = _normalize(l + v)
    ndh = np.maximum(np.sum(n * h, -1), 0.0)
    if model == "blinn_phong":
        return specular * ((shininess + 8) / (8 * np.pi) * ndh ** shininess)[:, None]
    if model != "ggx":
        raise ValueError(f"unknown model {model!r}")
    eps = np.finfo(np.float64).eps
    alpha2 = 2.0 / (shininess + 2.0)
    ndl = np.maximum(np.sum(n * l, -1), eps)
    ndv = np.maximum(np.sum(n * v, -1), eps)
    D = alpha2 / (np.pi * (ndh ** 2 * (alpha2 - 1) + 1) ** 2)

    def G1(x):
        return 2 * x / (x + np.sqrt(alpha2 + (1 - alpha2) * x * x))

    vdh = np.clip(np.sum(v * h, -1), 0.0, 1.0)
    F = specular + np.where(specular > 0, (1 - specular) * ((1 - vdh) ** 5)[:, None], 0.0)  # F0 = 0: no lobe
    return F * (D * G1(ndl) * G1(ndv) / (4 * ndl * ndv))[:, None]


def shade(position, normal, eye, albedo, specular, shininess, lights, *, model="blinn_phong",
          ambient=0.0, emission=None, light_block=64, sample_block=16384):
    """Radiance (..., 3) float64; same model as jaxrtg.aa.shade in jaxrtg/aa/shading.py (the blocking options are ignored)."""
    del light_block, sample_block
    P = np.asarray(position, np.float64)
    shape = np.broadcast_shapes(P.shape, np.shape(normal), np.shape(eye), np.shape(albedo),
                                np.shape(specular), np.shape(shininess) + (3,))
    P, N, E, A, S = (np.broadcast_to(np.asarray(a, np.float64), shape).reshape(-1, 3)
                     for a in (position, normal, eye, albedo, specular))
    shin = np.broadcast_to(np.asarray(shininess, np.float64), shape[:-1]).reshape(-1)
    V = _normalize(E - P)
    out = np.asarray(ambient, np.float64) * A
    if emission is not None:
        out = out + np.broadcast_to(np.asarray(emission, np.float64), shape).reshape(-1, 3)
    for pos, color, directional in zip(np.asarray(lights.positions, np.float64),
                                       np.asarray(lights.colors, np.float64),
                                       np.asarray(lights.directional, bool)):
        if directional:
            L = np.broadcast_to(_normalize(pos), P.shape)
            atten = np.ones(len(P))
        else:
            d = pos - P
            dist2 = np.maximum(np.sum(d * d, -1), np.finfo(np.float64).tiny)
            L = d / np.sqrt(dist2)[:, None]
            atten = 1.0 / dist2
        cos = np.maximum(np.sum(N * L, -1), 0.0)
        brdf = A / np.pi + specular_brdf(model, N, L, V, S, shin)
        out = out + brdf * color * (cos * atten)[:, None]
    return out.reshape(shape)


def material_lookup(table, material_id, uv, duv_dx, duv_dy, mipmaps, *, mode="aniso", max_aniso=16,
                    wrap="periodic"):
    """Per-sample (albedo, specular, shininess, emission, valid), as jaxrtg.aa.material_lookup."""
    mid = np.asarray(material_id, np.int64)
    valid = mid >= 0
    m = np.where(valid, mid, 0)

    def gather(key):
        v = np.asarray(table[key], np.float64)[m]
        return np.where(valid[..., None] if v.ndim > mid.ndim else valid, v, 0.0)

    albedo = gather("diffuse")
    tex_id = np.asarray(table["texture_id"])[m]
    for k, mip in enumerate(mipmaps):
        sel = valid & (tex_id == k)
        if np.any(sel):
            texel = sample(mip, np.asarray(uv)[sel], np.broadcast_to(duv_dx, np.shape(uv))[sel],
                           np.broadcast_to(duv_dy, np.shape(uv))[sel], mode=mode, max_aniso=max_aniso, wrap=wrap)
            rgb = np.repeat(texel[:, :1], 3, axis=1) if texel.shape[1] < 3 else texel[:, :3]
            albedo[sel] = albedo[sel] * rgb
    return albedo, gather("specular"), gather("shininess"), gather("emission"), valid
