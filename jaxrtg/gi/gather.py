"""The instant-radiosity gather: indirect light at receivers from VPLs, chunked over VPLs.

For a receiver x (normal n_x, albedo rho) and a VPL at y (normal n_y, flux Phi), d = |y - x|:

    L(x) = rho/pi · sum_VPL Phi · max(0, cos_x) · max(0, cos_y) / (pi · max(d², d_min²)) · V

(W / (m^2 sr) in scene units: radiance when Phi is in W and lengths in the scene's unit). The
clamp d_min bounds the 1/d^2 singularity of nearby VPLs (the usual bias bound; default 2 % of
the scene's bounding-box diagonal, see :func:`default_clamp`). The gather runs over fixed
chunks of VPLs one after the other (unrolled), so memory stays (receivers x chunk); the VPL axis shards over
devices (``devices=``), each device summing its share and the partial sums added by ``psum``.

Visibility V per (VPL, receiver) pair:

- ``"ism"``: the receiver's distance against the VPL's ISM with percentage-closer filtering
  (the 2 x 2 texels around its projection, bilinear weights; each lit when
  ``d <= stored + bias``), bias = ``d · delta · (1 + min(tan theta_x, 16)) · ISM_BIAS``, delta
  the map's pixel angle at that texel and theta_x the receiver's angle to the VPL: a texel's
  points lie anywhere in the texel's cone, and a surface tilted by theta_x moves in depth by
  about d · delta · tan theta_x across it;
- ``"exact"``: a (N, M) 0/1 mask (Embree shadow rays, :func:`exact_visibility`);
- ``"none"``: no occlusion (furnace checks).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.gi.paraboloid import frame, pixel_angle

__all__ = ["gather", "default_clamp", "pair_mask", "ism_pair_visibility", "ISM_BIAS", "CHUNK"]

#: scale of the ISM depth bias, in texel footprints: the best common value of a sweep over
#: 0.25-2 for both point sets at R = 16, 32, 64 (docs/gi.md)
ISM_BIAS = 0.7
#: VPLs per gather step (fewer when a device has fewer; the steps are unrolled, so compile time
#: grows with VPLs / CHUNK)
CHUNK = 128
_MAX_TAN = 16.0


def default_clamp(scene) -> float:
    """d_min: 2 % of the scene's bounding-box diagonal (scene units)."""
    lo, hi = scene.bounds()
    return 0.02 * float(np.linalg.norm(hi - lo))


def _vdot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _terms(x, nx, p, n, t, b):
    """Pair geometry of receivers (x, nx) and VPLs (p, n, t, b), each a list of 3 component
    arrays that broadcast against each other (e.g. (M, 1) against (1, C)): the offset
    w = x - p, distance d, 1/d, l_z = cos_y, cos_x, and the VPL frame's (l_x, l_y).

    Vectors are held as three arrays, not (..., 3) stacks, and nothing is stacked, so the
    gather's whole pair computation is one XLA:CPU loop (a stack or a sum over a minor axis of 3
    splits it into loops that write (M, C) arrays between them)."""
    w = [x[j] - p[j] for j in range(3)]
    d = jnp.sqrt(_vdot(w, w))
    inv = 1.0 / jnp.maximum(d, 1e-30)
    lz = _vdot(w, n) * inv
    cos_x = -_vdot(nx, w) * inv
    return d, lz, cos_x, _vdot(w, t) * inv, _vdot(w, b) * inv


def _weight(d, lz, cos_x, c2):
    """max(0, cos_x) max(0, cos_y) / (pi max(d^2, d_min^2)) (the 1e-30 floor: clamp=0 with a
    VPL on a receiver gives 0, not 0/0)."""
    return jnp.maximum(cos_x, 0.0) * jnp.maximum(lz, 0.0) / (
        math.pi * jnp.maximum(jnp.maximum(d * d, c2), 1e-30))


def _ism_test(flat, base, d, lz, cos_x, lx, ly, resolution: int):
    """Fraction of the 2 x 2 texels around the receiver's projection (bilinear weights:
    percentage-closer filtering) whose depth plus bias reaches it. ``flat``: the maps
    flattened (N R R,); ``base``: each pair's map offset (its VPL's index x R^2), so each tap
    is one scalar lookup."""
    r = resolution
    s = 1.0 / (1.0 + jnp.maximum(lz, 0.0))
    mx, my = lx * s, ly * s
    px, py = (mx + 1.0) * (0.5 * r), (1.0 - my) * (0.5 * r)
    c = jnp.clip(cos_x, 1e-6, 1.0)
    tan = jnp.minimum(jnp.sqrt(jnp.maximum(1.0 - c * c, 0.0)) / c, _MAX_TAN)
    reach = d - d * pixel_angle(mx * mx + my * my, r) * (1.0 + tan) * ISM_BIAS
    gx, gy = px - 0.5, py - 0.5
    x0, y0 = jnp.floor(gx), jnp.floor(gy)
    fx, fy = gx - x0, gy - y0
    ix, iy = x0.astype(jnp.int32), y0.astype(jnp.int32)
    out = 0.0
    for dy in (0, 1):
        for dx in (0, 1):
            tx = jnp.clip(ix + dx, 0, r - 1)
            ty = jnp.clip(iy + dy, 0, r - 1)
            w = (fx if dx else 1.0 - fx) * (fy if dy else 1.0 - fy)
            out = out + w * (reach <= flat[base + ty * r + tx])
    return out


def _columns(a):
    """(K, 3) -> three (K, 1) columns; :func:`_rows` -> three (1, K) rows."""
    return [a[:, j:j + 1] for j in range(3)]


def _rows(a):
    return [a[None, :, j] for j in range(3)]


def _local(x, nx, rho, vp, vn, vflux, vis, clamp, mode: str, chunk: int, resolution: int):
    """One device's share: the gather over its VPLs (a multiple of ``chunk``).

    The chunks are unrolled in Python (static slices), not a ``fori_loop``: XLA:CPU runs the
    loops inside a while body several times slower than the same loops at the top level
    (measured 2-3x on the gather's pairs)."""
    num = vp.shape[0]
    t_all, b_all = frame(vn)
    c2 = clamp * clamp
    rr = resolution * resolution
    flat = vis.reshape(-1)
    xs, ns = _columns(x), _columns(nx)
    acc = jnp.zeros(x.shape[:1] + (3,), x.dtype)
    for s in range(0, num, chunk):
        sl = lambda a: _rows(a[s:s + chunk])  # noqa: E731
        d, lz, cos_x, lx, ly = _terms(xs, ns, sl(vp), sl(vn), sl(t_all), sl(b_all))
        g = _weight(d, lz, cos_x, c2)
        if mode == "ism":
            base = (jnp.arange(s, s + chunk, dtype=jnp.int32) * rr)[None]
            g = g * _ism_test(flat, base, d, lz, cos_x, lx, ly, resolution)
        elif mode == "exact":
            g = g * vis[s:s + chunk].T.astype(g.dtype)
        acc = acc + g @ vflux[s:s + chunk]
    return rho / math.pi * acc


@functools.partial(jax.jit, static_argnames=("mode", "chunk", "resolution"))
def _gather_one(x, nx, rho, vp, vn, vflux, vis, clamp, mode, chunk, resolution):
    return _local(x, nx, rho, vp, vn, vflux, vis, clamp, mode, chunk, resolution)


@functools.lru_cache(maxsize=8)
def _sharded(devices: tuple, mode: str, chunk: int, resolution: int):
    from jax.sharding import Mesh, PartitionSpec as P

    mesh = Mesh(np.asarray(devices), ("vpl",))

    def body(x, nx, rho, vp, vn, vflux, vis, clamp):
        part = _local(x, nx, rho, vp, vn, vflux, vis, clamp, mode, chunk, resolution)
        return jax.lax.psum(part, "vpl")

    vis_spec = P("vpl") if mode in ("ism", "exact") else P()
    f = jax.shard_map(body, mesh=mesh,
                      in_specs=(P(), P(), P(), P("vpl"), P("vpl"), P("vpl"), vis_spec, P()),
                      out_specs=P(), check_vma=False)
    return jax.jit(f), mesh


def gather(points, normals, albedo, vpls, *, visibility: str = "ism", data=None,
           clamp: float, resolution: int = 1, chunk: int = CHUNK, devices=None):
    """Indirect radiance (M, 3) float32 at receivers from VPLs (formula in the module
    docstring).

    Args:
        points, normals, albedo: (M, 3) receivers: positions, unit normals, diffuse albedo.
        vpls: :class:`~jaxrtg.gi.VPLs` (N).
        visibility: ``"ism"`` (``data`` = (N, R, R) ISM depth maps), ``"exact"`` (``data`` =
            (N, M) 0/1 mask) or ``"none"``.
        clamp: d_min (scene units, >= 0).
        resolution: R of the ISMs (``"ism"``).
        chunk: VPLs per step (at most; fewer when there are fewer VPLs per device).
        devices: a sequence of devices to shard the VPL axis over (``jax.sharding``); the
            result equals one device's up to float summation order.
    """
    num = len(vpls)
    ndev = 1 if devices is None else len(devices)
    chunk = min(int(chunk), 8 * -(-num // (8 * ndev)))
    per = chunk * ndev
    pad = (-num) % per
    vp, vn, vf = vpls.position, vpls.normal, vpls.flux
    vis = jnp.zeros((num, 1, 1), jnp.float32) if data is None else jnp.asarray(data)
    if pad:
        def z(a, v=0.0):
            return jnp.concatenate([a, jnp.full((pad,) + a.shape[1:], v, a.dtype)])
        vp, vf = z(vp), z(vf)
        up = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 1.0], vn.dtype), (pad, 3))
        vn = jnp.concatenate([vn, up])
        vis = z(vis, 0) if visibility != "none" else vis
    if visibility == "none":
        vis = jnp.zeros((vp.shape[0], 1, 1), jnp.float32)
    args = (jnp.asarray(points, jnp.float32), jnp.asarray(normals, jnp.float32),
            jnp.asarray(albedo, jnp.float32), vp, vn, vf, vis, jnp.float32(clamp))
    if devices is None:
        return _gather_one(*args, mode=visibility, chunk=int(chunk), resolution=int(resolution))
    f, mesh = _sharded(tuple(devices), visibility, int(chunk), int(resolution))
    from jax.sharding import NamedSharding, PartitionSpec as P

    shard = NamedSharding(mesh, P("vpl"))
    rep = NamedSharding(mesh, P())
    placed = [jax.device_put(a, rep) for a in args[:3]]
    placed += [jax.device_put(a, shard) for a in args[3:6]]
    placed.append(jax.device_put(vis, shard if visibility != "none" else rep))
    placed.append(jax.device_put(args[7], rep))
    return f(*placed)


@functools.partial(jax.jit, static_argnames=("resolution",))
def pair_mask(points, normals, vpl_position, vpl_normal, *, resolution: int = 1):
    """(M, N) bool: pairs of VPLs (``vpl_position``, ``vpl_normal`` (M, 3)) and receivers
    (``points``, ``normals`` (N, 3)) where both cosines are > 0 (the only pairs that carry
    light). ``resolution`` is not used (kept for callers that pass the ISM's)."""
    t, b = frame(vpl_normal)
    _, lz, cos_x, _, _ = _terms(_rows(points), _rows(normals), _columns(vpl_position),
                                _columns(vpl_normal), _columns(t), _columns(b))
    return (cos_x > 0) & (lz > 0)


@functools.partial(jax.jit, static_argnames=("resolution",))
def ism_pair_visibility(depth_maps, vpl_position, vpl_normal, points, normals, resolution: int):
    """(N, M) float32 in [0, 1]: the ISM shadow test of every (VPL, receiver) pair, as the
    gather weighs it (lit when >= 0.5 for agreement counts)."""
    t, b = frame(vpl_normal)
    terms = _terms(_rows(points), _rows(normals), _columns(vpl_position), _columns(vpl_normal),
                   _columns(t), _columns(b))
    base = (jnp.arange(vpl_position.shape[0], dtype=jnp.int32) * resolution * resolution)[:, None]
    return _ism_test(depth_maps.reshape(-1), base, *terms, resolution)


def exact_visibility(caster, vpls, points, normals) -> np.ndarray:
    """(M, N) uint8 exact visibility of every pair of one of the M ``vpls`` and a receiver
    (``points``, ``normals`` (N, 3)) that carries light (both cosines > 0; the other pairs
    are 0): one Embree shadow ray each through ``caster`` (:class:`~jaxrtg.gi.RayCaster`,
    host)."""
    mask = np.asarray(pair_mask(jnp.asarray(points, jnp.float32), jnp.asarray(normals, jnp.float32),
                                vpls.position, vpls.normal))
    j, i = np.nonzero(mask)
    out = np.zeros(mask.shape, np.uint8)
    p = np.asarray(points, np.float64)
    y = np.asarray(vpls.position, np.float64)
    out[j, i] = caster.visible(p[i], y[j])
    return out
