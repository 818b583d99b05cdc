"""The three jitted passes behind :func:`jaxrtg.aa.classify` (see its module for the rule).

Most pixels hold one cluster: every sample is compatible with sample 0 (or all are background)
and no flag makes loners. Those pixels need no clustering at all, so classification runs as

1. :func:`pixel_pass`, every pixel: the light flag, whether the pixel has a textured sample, and
   whether it is *simple* (one cluster) as far as geometry and lights tell: elementwise tests of
   each sample against sample 0, no gathers, no scatters;
2. :func:`texture_pass`, only the pixels with a textured sample (compacted to a static bucket): the
   texture flag (two filtered lookups per pixel), and the final simple mask;
3. :func:`edge_pass`, only the pixels that are not simple (compacted to a static bucket): the
   greedy rule of :func:`grow` on their rows, merged with the constant plan of a simple pixel
   (cluster 0 of all S samples, its representative the sample nearest the pattern's centroid).

Per-cluster sizes and representatives come from masked reductions per grown cluster (at most
``GROWN_CLUSTERS`` + the background one; every other cluster is a single sample), and the
per-cluster arrays are placed with one scatter per pass over the compacted rows only. Shapes of
passes 2 and 3 come in a few sizes per octave (:func:`bucket`), so frames reuse their compiles.

The passes take G-buffer fields as (H, W, S[, C]) and work on ``(R, S)`` rows (R pixels) inside;
normals are split into three planes, since reductions over a minor axis of length 3 are slow on CPU.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrtg.aa.tables import texture_flags_of

#: Largest spp the packed representative key supports, and the grid (1/OFFSET_GRID pixel) on
#: which sample offsets are compared when picking a representative.
MAX_SAMPLES = 256
OFFSET_GRID = 4096
#: Clusters grown per pixel (loners aside); samples left over are shaded one by one.
GROWN_CLUSTERS = 4
#: Smallest row bucket of the compacted passes, and bucket sizes per octave above it.
MIN_ROWS = 64
BUCKET_STEPS = 4


def _rows(a):
    """(H, W, S, ...) -> (H * W, S, ...) (free inside jit)."""
    return a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])


def bucket(n: int, steps: int = BUCKET_STEPS) -> int:
    """Rows of a compacted pass for ``n`` pixels, at least MIN_ROWS: the next of ``steps``
    sizes per octave, ``(steps + j) * 2**k`` for j < steps (``steps`` a power of two). At most
    ``1 / steps`` of the rows are padding (a pass costs about its rows; powers of two, the
    former buckets, wasted up to half)."""
    n = max(int(n), MIN_ROWS)
    unit = 1 << max(0, (n - 1).bit_length() - steps.bit_length())  # rows per step in n's octave
    return -(-n // unit) * unit


class Tolerances(NamedTuple):
    """Scalar thresholds of the compatibility test (traced: changing them does not recompile)."""

    depth: jax.Array
    cos: jax.Array
    specular: jax.Array


class Samples(NamedTuple):
    """What the compatibility test reads per sample, each (R, S) (normal split into planes)."""

    tri: jax.Array
    mat: jax.Array
    depth: jax.Array
    nx: jax.Array
    ny: jax.Array
    nz: jax.Array
    lobe: jax.Array  # Blinn-Phong exponent where the material is specular, else 0
    bg: jax.Array


def samples(tri, mat, depth, normal, shin, spec) -> Samples:
    """Per-sample features; ``normal`` (R, S, 3) is normalised (zero stays zero)."""
    nx, ny, nz = normal[..., 0], normal[..., 1], normal[..., 2]
    length = jnp.maximum(jnp.sqrt(nx * nx + ny * ny + nz * nz), 1e-30)
    lobe = jnp.where(_of(spec, mat), _of(shin, mat), 0.0)
    return Samples(tri, mat, depth, nx / length, ny / length, nz / length, lobe, tri < 0)


def _of(table, index):
    """``table[index]`` for a small per-material table (index clamped: a default-mode gather from a
    tiny table costs ~30 ns per element on CPU, a clamped one ~2 ns)."""
    return jnp.take(table, index, mode="clip")


def compatible(f: Samples, k: Samples, tol: Tolerances) -> jax.Array:
    """(R, S) bool: each (free, covered) sample is compatible with its row's leader ``k`` ((R, 1) fields).

    Same primitive and material, relative depth jump below ``tol.depth``, normal angle cosine
    above ``tol.cos`` and, on specular materials, ``lobe * (1 - cos) < tol.specular``.
    """
    same = (f.tri == k.tri) & (f.mat == k.mat)
    dz = jnp.abs(f.depth - k.depth) < tol.depth * jnp.maximum(jnp.minimum(f.depth, k.depth), 1e-30)
    cos = jnp.clip(f.nx * k.nx + f.ny * k.ny + f.nz * k.nz, -1.0, 1.0)
    lobe = (f.lobe * (1.0 - cos) < tol.specular) | (f.lobe == 0.0)
    return same & dz & (cos > tol.cos) & lobe


def _pick(f: Samples, k) -> Samples:
    """The fields of sample ``k`` (R, 1) of each row, as (R, 1) arrays."""
    return Samples(*(jnp.take_along_axis(a, k, axis=1, mode="clip") for a in f))


def _quantized(offsets):
    """(S,) int32 x and y of the sample offsets on the 1/OFFSET_GRID pixel grid."""
    q = jnp.round(offsets * OFFSET_GRID).astype(jnp.int32)
    return q[:, 0], q[:, 1]


def _representative(members, qx, qy):
    """(R, 1) int32 count and representative of each row's cluster ``members`` (R, S): the member
    nearest the members' centroid in L1 distance, in exact integer arithmetic (the lower index
    on ties, so that symmetric patterns break ties alike on every backend)."""
    s = members.shape[1]
    k = jnp.sum(members, axis=1, keepdims=True, dtype=jnp.int32)
    sx = jnp.sum(jnp.where(members, qx, 0), axis=1, keepdims=True)
    sy = jnp.sum(jnp.where(members, qy, 0), axis=1, keepdims=True)
    dist = jnp.abs(k * qx - sx) + jnp.abs(k * qy - sy)
    key = jnp.where(members, dist * MAX_SAMPLES + jnp.arange(s, dtype=jnp.int32), jnp.iinfo(jnp.int32).max)
    return k, jnp.min(key, axis=1, keepdims=True) % MAX_SAMPLES


def grow(f: Samples, loner, offsets, tol: Tolerances):
    """The greedy rule on (R, S) rows; returns cluster, rep, count, shade (R, S) and num (R,).

    The greedy rule in sample order ("join the first compatible leader, else lead") equals growing
    one cluster at a time: the first unassigned sample leads, every unassigned sample compatible
    with it joins (compatibility is symmetric). Loners lead themselves up front and background
    samples form one cluster up front; after GROWN_CLUSTERS rounds the samples still unassigned
    are shaded alone (never coarser than the rule).
    """
    r, s = f.tri.shape
    idx = jnp.arange(s, dtype=jnp.int32)
    qx, qy = _quantized(offsets)
    first_bg = jnp.argmax(f.bg, axis=1).astype(jnp.int32)[:, None]
    lead_of = jnp.where(loner, idx, jnp.where(f.bg, first_bg, -1))
    # Size and representative of every sample's cluster; single samples are their own.
    k, rep = _representative(f.bg, qx, qy)  # the background cluster
    count_of = jnp.where(f.bg, k, 1).astype(jnp.int32)
    rep_of = jnp.where(f.bg, rep, idx)

    def round_(_, state):  # one loop body: compiled once, however many rounds
        lead_of, count_of, rep_of = state
        free = lead_of < 0
        active = jnp.any(free, axis=1, keepdims=True)
        k = jnp.argmax(free, axis=1).astype(jnp.int32)[:, None]
        join = free & (compatible(f, _pick(f, k), tol) | (idx == k)) & active
        size, rep = _representative(join, qx, qy)
        return jnp.where(join, k, lead_of), jnp.where(join, size, count_of), jnp.where(join, rep, rep_of)

    lead_of, count_of, rep_of = jax.lax.fori_loop(0, min(GROWN_CLUSTERS, s), round_, (lead_of, count_of, rep_of))
    lead_of = jnp.where(lead_of < 0, idx, lead_of)
    leader = lead_of == idx
    # Leaders are numbered in sample order: cluster id = rank of the leader among leaders.
    rank = jnp.cumsum(leader, axis=1, dtype=jnp.int32) - leader
    cluster = jnp.take_along_axis(rank, lead_of, axis=1)
    # Each leader writes its cluster's (rep, count, shade) to slot ``rank`` of its row, packed
    # into one int32 (rep < 256: 8 bits, count <= 256: 9 bits, shade: 1 bit); -1 = unused.
    packed = rep_of | (count_of << 8) | ((~f.bg).astype(jnp.int32) << 17)
    slot = jnp.where(leader, jnp.arange(r, dtype=jnp.int32)[:, None] * s + rank, r * s)
    per = jnp.full(r * s, -1, jnp.int32).at[slot.ravel()].set(packed.ravel(), mode="drop").reshape(r, s)
    used = per >= 0
    return (cluster, jnp.where(used, per & 255, -1), jnp.where(used, (per >> 8) & 511, 0),
            used & ((per >> 17) & 1).astype(bool), jnp.sum(leader, axis=1, dtype=jnp.int32))


@functools.partial(jax.jit, static_argnames=("use_lights",))
def pixel_pass(tri, mat, depth, normal, position, shin, spec, textured, light_pos, point, light_tol, tol,
               *, use_lights: bool):
    """Pass 1 over every pixel (N = H * W); G-buffer fields (H, W, S[, 3]).

    Returns:
        candidate (N,) bool: one cluster unless the texture flag says otherwise;
        has_tex (N,) bool: the pixel has a covered sample of a textured material;
        tex_sample (N,) int32: its first such sample;
        light (N,) bool: the light flag; counts () int32 of pixels with textures and of
        non-candidates.
    """
    tri, mat, depth, normal, position = (_rows(a) for a in (tri, mat, depth, normal, position))
    f = samples(tri, mat, depth, normal, shin, spec)
    s = tri.shape[1]
    # Sample 0's features from its own slice, not sliced from ``f``: the same elementwise values,
    # and ``f`` then has one consumer, so XLA fuses it into the test instead of writing it out.
    first = samples(tri[:, :1], mat[:, :1], depth[:, :1], normal[:, :1], shin, spec)
    one = jnp.all(compatible(f, first, tol) | (jnp.arange(s) == 0), axis=1)
    any_bg = jnp.any(f.bg, axis=1)
    candidate = jnp.where(any_bg, jnp.all(f.bg, axis=1), one)
    if use_lights:
        light = light_flags(tri, position, light_pos, point, light_tol)
        candidate = candidate & ~light
    else:
        light = jnp.zeros(tri.shape[:1], bool)
    tex = ~f.bg & _of(textured, mat)
    has_tex = jnp.any(tex, axis=1)
    return (candidate, has_tex, jnp.argmax(tex, axis=1).astype(jnp.int32), light,
            jnp.sum(has_tex, dtype=jnp.int32), jnp.sum(~candidate, dtype=jnp.int32))


def light_flags(tri, position, light_pos, point, tol):
    """(N,) bool: ``(r / d)² > tol``, r the pixel's extent over the samples of sample 0's primitive,
    d the distance from sample 0 to the nearest point light (``point`` (L,) marks them)."""
    px, py, pz = position[..., 0], position[..., 1], position[..., 2]
    x0, y0, z0 = px[:, 0], py[:, 0], pz[:, 0]
    same = (tri == tri[:, :1]) & (tri >= 0)
    d2 = jnp.where(same, (px - x0[:, None]) ** 2 + (py - y0[:, None]) ** 2 + (pz - z0[:, None]) ** 2, 0.0)
    # A max over the S columns one by one (exact, like jnp.max): XLA fuses it with the distances
    # instead of writing the (N, S) distances out for a separate reduction.
    r2 = functools.reduce(jnp.maximum, (d2[:, i] for i in range(d2.shape[1])))

    def nearest(i, d2):  # one light at a time: (N,) planes vectorise; an (N, L) array would not
        lx, ly, lz = light_pos[i, 0], light_pos[i, 1], light_pos[i, 2]
        di = (x0 - lx) ** 2 + (y0 - ly) ** 2 + (z0 - lz) ** 2
        return jnp.where(point[i], jnp.minimum(d2, di), d2)

    d2 = jax.lax.fori_loop(0, light_pos.shape[0], nearest, jnp.full(x0.shape, jnp.inf, position.dtype))
    return (tri[:, 0] >= 0) & (r2 > tol * d2)


@functools.partial(jax.jit, static_argnames=("rows",))
def texture_pass(candidate, has_tex, tex_sample, mat, uv, duv_dx, duv_dy, offsets, tables, tol, *, rows: int):
    """Pass 2 over the ``rows``-bucket of pixels with a textured sample (see
    :func:`jaxrtg.aa.tables.texture_flags_of`). Returns texture flags (N,), the final simple
    mask (N,) and the number of pixels that are not simple ()."""
    mat, uv, duv_dx, duv_dy = (_rows(a) for a in (mat, uv, duv_dx, duv_dy))
    n, s = mat.shape
    pix = jnp.nonzero(has_tex, size=rows, fill_value=n)[0]
    valid = pix < n
    k = tex_sample[jnp.minimum(pix, n - 1)]
    at = jnp.minimum(pix, n - 1) * s + k
    flat = lambda a: a.reshape(n * s, -1)[at]  # noqa: E731
    m = jnp.where(valid, mat.reshape(-1)[at], -1)
    flags = texture_flags_of(tables, m, flat(uv), flat(duv_dx), flat(duv_dy), offsets, k, tol)
    texflag = jnp.zeros(n, bool).at[pix].set(flags & valid, mode="drop")
    simple = candidate & ~texflag
    return texflag, simple, jnp.sum(~simple, dtype=jnp.int32)


@functools.partial(jax.jit, static_argnames=("rows",))
def edge_pass(simple, tri, mat, depth, normal, offsets, shin, spec, textured, texflag, light, tol, *, rows: int):
    """Pass 3: the greedy rule on the ``rows``-bucket of pixels that are not simple, merged with
    the plan of a simple pixel everywhere else. Returns cluster, rep, count, shade (H, W, S),
    num_clusters (H, W) and the number of clusters to shade ()."""
    h, w = tri.shape[:2]
    tri, mat, depth, normal = (_rows(a) for a in (tri, mat, depth, normal))
    n, s = tri.shape
    pix = jnp.nonzero(~simple, size=rows, fill_value=n)[0]
    take = lambda a: a[jnp.minimum(pix, n - 1)]  # noqa: E731 (rows past the count are dropped below)
    f = samples(take(tri), take(mat), take(depth), take(normal), shin, spec)
    loner = ((take(texflag)[:, None] & _of(textured, f.mat)) | take(light)[:, None]) & ~f.bg
    parts = grow(f, loner, offsets, tol)
    # A simple pixel: cluster 0 holds all samples, led by sample 0.
    qx, qy = _quantized(offsets)
    _, rep_all = _representative(jnp.ones((1, s), bool), qx, qy)
    c0 = jnp.arange(s) == 0
    base = (jnp.zeros((n, s), jnp.int32), jnp.broadcast_to(jnp.where(c0, rep_all[0], -1), (n, s)),
            jnp.broadcast_to(jnp.where(c0, s, 0), (n, s)).astype(jnp.int32), c0 & (tri[:, :1] >= 0),
            jnp.ones(n, jnp.int32))
    cluster, rep, count, shade, num = (b.at[pix].set(p, mode="drop") for b, p in zip(base, parts))
    grid = lambda a: a.reshape((h, w) + a.shape[1:])  # noqa: E731
    return (grid(cluster), grid(rep), grid(count), grid(shade), grid(num), jnp.sum(shade, dtype=jnp.int32))
