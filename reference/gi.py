"""NumPy twin of ``jaxrtg.gi``: exact visibility (Embree), photon-shot VPLs, brute-force gather.

Written to be read and trusted, not to be fast. Same ``render`` signature as
``jaxrtg.gi.render`` (only ``visibility="exact"``); the differences are the ones that make it a
reference: primary hits and every shadow ray are cast with Embree (``jaxrtg.gi.RayCaster``,
host code), and VPLs are photons shot from each light with exact ray casting
(:func:`shoot_vpls`) instead of texels of a reflective shadow map. Both VPL sets are unbiased
estimates of one bounce, so the two renders agree in expectation.

Radiometry (millimetres, W, sr; see docs/gi.md): a point light of radiant intensity I·c gives a
diffuse point x of albedo rho the radiance ``rho/pi · I c · max(0, n·l) / d^2 · V``. A VPL of
flux
Phi at y with normal n_y gives ``Phi · (rho/pi) · max(0, cos_x) · max(0, cos_y) / (pi ·
max(d^2, d_min^2)) · V``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.exact import RayCaster
from jaxrtg.raster.patterns import sample_offsets


def face_normals(scene) -> np.ndarray:
    """(F, 3) unit geometric normals normalize((v1 - v0) x (v2 - v0))."""
    v = scene.vertices[scene.faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def albedo(scene, face, bary) -> np.ndarray:
    """Diffuse albedo (N, 3) at points given by face (N,) and barycentrics (N, 2) of vertices 1
    and 2: the material's diffuse colour times its texture (bilinear, repeat, uv as in OBJ
    files: v up, texel row 0 at the top, texel centres at (i + 0.5) / W)."""
    face = np.asarray(face)
    mats = scene.material_table()
    fm = scene.face_material[face]
    out = mats["diffuse"][fm].astype(np.float64)
    textures = scene.textures()
    if not textures or scene.uv is None:
        return out
    w = np.concatenate([1 - bary.sum(1, keepdims=True), bary], axis=1)
    uv = np.einsum("nk,nkc->nc", w, scene.uv[scene.faces[face]])
    for t, tex in enumerate(textures):
        sel = mats["texture_id"][fm] == t
        if not sel.any():
            continue
        h, wd = tex.shape[:2]
        x = uv[sel, 0] * wd - 0.5
        y = (1.0 - uv[sel, 1]) * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        xi = [np.mod(x0, wd).astype(int), np.mod(x0 + 1, wd).astype(int)]
        yi = [np.mod(y0, h).astype(int), np.mod(y0 + 1, h).astype(int)]
        val = ((1 - fy) * ((1 - fx) * tex[yi[0], xi[0]] + fx * tex[yi[0], xi[1]])
               + fy * ((1 - fx) * tex[yi[1], xi[0]] + fx * tex[yi[1], xi[1]]))
        val = val[:, :3] if val.shape[1] >= 3 else np.repeat(val[:, :1], 3, axis=1)
        out[sel] *= val
    return out


def receivers(scene, camera, caster: RayCaster, *, spp: int = 1) -> SimpleNamespace:
    """Primary hits of ``spp`` samples per pixel (the rotated pattern of
    ``jaxrtg.raster.gbuffer``): face (H, W, S) int32 (-1: background), position, normal,
    albedo (H, W, S, 3) float64."""
    w, h = camera.width, camera.height
    off = sample_offsets(spp, "rotated")
    y, x = np.mgrid[0:h, 0:w]
    px = x[..., None] + off[:, 0]
    py = y[..., None] + off[:, 1]
    tan = float(camera.tan_half_fov)
    right, up, fwd = (np.asarray(a, np.float64) for a in (camera.right, camera.up, camera.forward))
    xn = (px / w * 2 - 1) * tan * w / h
    yn = (1 - py / h * 2) * tan
    d = xn[..., None] * right + yn[..., None] * up + fwd
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    eye = np.asarray(camera.eye, np.float64)
    face, t, bary = caster.intersect(np.broadcast_to(eye, d.shape).reshape(-1, 3), d.reshape(-1, 3))
    hit = face >= 0
    pos = np.zeros((len(face), 3))
    nrm = np.zeros((len(face), 3))
    alb = np.zeros((len(face), 3))
    tri = scene.vertices[scene.faces[face[hit]]]
    wts = np.concatenate([1 - bary[hit].sum(1, keepdims=True), bary[hit]], axis=1)
    pos[hit] = np.einsum("nk,nkc->nc", wts, tri)
    nrm[hit] = face_normals(scene)[face[hit]]
    alb[hit] = albedo(scene, face[hit], bary[hit])
    shape = (h, w, len(off))
    return SimpleNamespace(face=face.reshape(shape), position=pos.reshape(shape + (3,)),
                           normal=nrm.reshape(shape + (3,)), albedo=alb.reshape(shape + (3,)))


def direct(scene, points, normals, albedos, caster: RayCaster) -> np.ndarray:
    """(N, 3) direct radiance from the scene's point lights with exact shadows."""
    out = np.zeros((len(points), 3))
    for light in scene.lights:
        to_l = light.position - points
        d2 = np.sum(to_l**2, axis=1)
        cos = np.maximum(np.sum(normals * to_l, axis=1), 0) / np.sqrt(np.maximum(d2, 1e-300))
        lit = cos > 0
        vis = np.zeros(len(points), bool)
        vis[lit] = caster.visible(points[lit], np.broadcast_to(light.position, (int(lit.sum()), 3)))
        out += (albedos / math.pi) * (light.intensity * light.color) * (cos * vis / d2)[:, None]
    return out


def shoot_vpls(scene, n: int, *, seed: int = 0, caster: RayCaster | None = None) -> SimpleNamespace:
    """VPLs by photon shooting: ``n`` directions from the point lights (split among them by
    power; per light a Latin-hypercube stratification of (cos theta, phi), uniform on the
    sphere), traced with Embree; each front-facing hit becomes a VPL of flux
    ``I c · (4 pi / n_light) · albedo``. Returns position, normal, flux ((K, 3) float64,
    K <= n: misses and back-facing hits carry nothing and are dropped)."""
    if n < 1:
        raise InputError(f"n must be >= 1, got {n}")
    caster = caster or RayCaster(scene.vertices, scene.faces)
    rng = np.random.default_rng(seed)
    power = np.array([l.intensity * float(np.mean(l.color)) for l in scene.lights])
    counts = np.maximum(1, np.round(n * power / power.sum()).astype(int))
    pos, nrm, flux = [], [], []
    for light, k in zip(scene.lights, counts):
        z = 1 - 2 * (np.arange(k) + rng.random(k)) / k
        phi = 2 * math.pi * (rng.permutation(k) + rng.random(k)) / k
        s = np.sqrt(np.maximum(0, 1 - z * z))
        d = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
        face, t, bary = caster.intersect(np.tile(light.position, (k, 1)), d)
        nf = face_normals(scene)[np.maximum(face, 0)]
        ok = (face >= 0) & (np.sum(nf * d, axis=1) < 0)
        pos.append(light.position + t[ok, None] * d[ok])
        nrm.append(nf[ok])
        rho = albedo(scene, face[ok], bary[ok])
        flux.append(light.intensity * light.color * (4 * math.pi / k) * rho)
    return SimpleNamespace(position=np.concatenate(pos), normal=np.concatenate(nrm),
                           flux=np.concatenate(flux))


def default_clamp(scene) -> float:
    """d_min: 2 % of the scene's bounding-box diagonal."""
    lo, hi = scene.bounds()
    return 0.02 * float(np.linalg.norm(hi - lo))


def gather(points, normals, albedos, vpls, caster: RayCaster | None, clamp: float,
           chunk: int = 1 << 21) -> np.ndarray:
    """(N, 3) indirect radiance at receivers from ``vpls`` (position, normal, flux), by brute
    force over every (receiver, VPL) pair; visibility by Embree (``caster=None``: none)."""
    out = np.zeros((len(points), 3))
    nv = len(vpls.position)
    per = max(1, chunk // max(nv, 1))
    for s in range(0, len(points), per):
        x, nx = points[s:s + per, None], normals[s:s + per, None]
        w = vpls.position[None] - x
        d2 = np.sum(w * w, axis=-1)
        d = np.sqrt(np.maximum(d2, 1e-300))
        cx = np.maximum(np.sum(nx * w, axis=-1) / d, 0)
        cy = np.maximum(-np.sum(vpls.normal[None] * w, axis=-1) / d, 0)
        g = cx * cy / (math.pi * np.maximum(d2, clamp**2))
        if caster is not None:
            live = g > 0
            vis = np.zeros(g.shape, bool)
            xs = np.broadcast_to(x, w.shape)[live]
            vis[live] = caster.visible(xs, np.broadcast_to(vpls.position[None], w.shape)[live])
            g = g * vis
        out[s:s + per] = albedos[s:s + per] / math.pi * (g @ vpls.flux)
    return out


def render(scene, camera=None, *, method: str = "ir", vpls: int = 1024,
           visibility: str = "exact", ism_resolution: int = 32, tau: float = 1.0,
           clamp: float | None = None, spp: int = 1, seed: int = 0) -> SimpleNamespace:
    """Reference instant radiosity: (direct, indirect, image) (H, W, 3) float64 radiance, box
    filtered over ``spp`` samples, and stats (vpls, clamp). ``ism_resolution`` and ``tau`` are
    accepted for the shared signature and unused (visibility is exact)."""
    if method != "ir":
        raise InputError(f"method must be 'ir', got {method!r}")
    if visibility != "exact":
        raise InputError(f"the reference casts exact shadow rays only; visibility must be "
                         f"'exact', got {visibility!r}")
    camera = camera or scene.camera
    caster = RayCaster(scene.vertices, scene.faces)
    clamp = default_clamp(scene) if clamp is None else float(clamp)
    g = receivers(scene, camera, caster, spp=spp)
    hit = g.face.reshape(-1) >= 0
    p, n, a = (x.reshape(-1, 3)[hit] for x in (g.position, g.normal, g.albedo))
    lights = shoot_vpls(scene, vpls, seed=seed, caster=caster)
    out = []
    for values in (direct(scene, p, n, a, caster), gather(p, n, a, lights, caster, clamp)):
        full = np.zeros((g.face.size, 3))
        full[hit] = values
        out.append(full.reshape(g.face.shape + (3,)).mean(axis=2))
    return SimpleNamespace(direct=out[0], indirect=out[1], image=out[0] + out[1],
                           stats=dict(vpls=len(lights.position), clamp=clamp, spp=spp))
