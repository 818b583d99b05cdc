"""Per-frame evaluation of a subdivision plan: one jit program of (plan, vertices, out).

1. Initial steps M0 -> M_k: per stencil tap count K, ``sum_t w[t] * V[idx[t]]`` unrolled (XLA
   fuses it into one loop; an einsum over gathered taps does not fuse).
2. Coarse normals (``normals="shading"``): face normals (cross products of the positions scaled
   by 1 / max |coordinate|, so that no product overflows or underflows in float32), summed over
   each vertex's incident faces, normalized.
3. The coarse vertices' own output points: short stencils over their stars, unrolled like step
   1. Then per configuration group one gather of the control points and one dense matmul with
   the group's table rows (P' x S). With shading normals the coarse positions and normals are
   gathered side by side, (S, n, 6), so one matmul gives both while a frame's matmul outputs stay
   within :data:`SHARED_MATMUL_BYTES`; with limit normals the position and two tangent tables
   are stacked into one (3P' x S) matmul and the normal is the normalized cross product of the
   (rescaled) tangents.
4. Each part is written at its offset into the welded output with ``dynamic_update_slice``,
   which XLA performs in place; the normals are normalized on the way.

The device form of the plan (tap groups, gathers, table rows) is derived from the plan's host
tables while tracing, so the plan holds every table once. Frames are a leading axis: (T, V, 3)
runs the per-frame program over the frames (a ``fori_loop`` writing frame t in place);
``jax.vmap`` of :func:`evaluate` batches it instead. ``evaluate(..., out=previous)`` donates the
previous result's memory to the new one (see :func:`evaluate`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.plan import Plan


class Subdivided(NamedTuple):
    """Output of :func:`evaluate`: ``positions`` and unit ``normals``, (N, 3) or (T, N, 3)
    (``normals`` None for ``normals="none"`` plans)."""

    positions: jax.Array
    normals: jax.Array


def _unit(x):
    # Explicit components: a keepdims reduction over a minor axis of 3 vectorizes badly on CPU.
    sq = x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2]
    return x * jax.lax.rsqrt(jnp.maximum(sq, jnp.finfo(x.dtype).tiny))[..., None]


def _shading_normals(dev, p1, inv_s):
    """(V_k, 3) unit vertex normals of the initial-steps mesh ``p1`` (scaled by ``inv_s``):
    the sum of its incident faces' normals (triangles: edge cross product; quads: diagonals)."""
    f = dev.faces
    q = p1 * inv_s
    if f.shape[1] == 3:
        fn = jnp.cross(q[f[:, 1]] - q[f[:, 0]], q[f[:, 2]] - q[f[:, 0]])
    else:
        fn = jnp.cross(q[f[:, 2]] - q[f[:, 0]], q[f[:, 3]] - q[f[:, 1]])
    fn = jnp.concatenate([fn, jnp.zeros((1, 3), p1.dtype)])          # padding face
    sums = jnp.concatenate([_taps(fn, idx) for idx in dev.normal_taps])
    return _unit(sums[dev.normal_order])


def _taps(x, idx: np.ndarray, w: np.ndarray | None = None):
    """``sum_t w[..., t, :] * x[idx[t]]`` for idx (K, R): (R, C), or (j, R, C) for w (j, K, R);
    w None sums the rows unweighted. One row gather of all K * R rows (XLA:CPU runs every gather
    as a kernel of its own, so K gathers would be K kernels to compile), then one weighted sum
    over the taps."""
    K, R = idx.shape
    g = x[idx.reshape(-1)].reshape(K, R, x.shape[-1])
    if w is None:
        return g.sum(0)
    return (jnp.asarray(w, x.dtype)[..., None] * g).sum(-3)


def _dot(a, b):
    return jnp.dot(a, b, precision=jax.lax.Precision.HIGHEST)


def _gather(x, idx: np.ndarray):
    """Control points ``x[idx]`` as the matmul operand (S, n * C), and their first element.

    The element is written into the output and overwritten later (:func:`_write`). It gives the
    gather a second user, which keeps XLA from fusing the (S, n, C) -> (S, n * C) reshape into
    the gather's loop (measured 2-4x slower, see docs/subdivision.md)."""
    g = x[idx]
    return g.reshape(idx.shape[0], -1), g[0, 0, 0]


#: Above this many bytes of matmul outputs per frame positions and normals get one matmul each
#: instead of one for both (see docs/subdivision.md, "How evaluate spends its time").
SHARED_MATMUL_BYTES = 16 << 20

#: A group with at most this many (output points x control points) is evaluated with the coarse
#: vertices' own points, as padded tap rows (one fused loop for all of them), instead of a
#: gather + matmul + writes of its own: fewer XLA ops (compile time) for a little more work.
SMALL_GROUP_TAPS = 32768

#: Compile option of the top-level program on CPU: XLA's memory-optimized schedule writes each
#: matmul output into the output right after computing it, which bounds the temporaries by about
#: one group's output (see docs/subdivision.md). Off the CPU the backend's default is used.
CPU_COMPILER_OPTIONS = {"xla_cpu_scheduler_type": "CPU_SCHEDULER_TYPE_MEMORY_OPTIMIZED"}


class _Device(NamedTuple):
    """The plan's tables in the layout the program reads (NumPy, derived while tracing)."""

    taps: list          # [(idx (K, n) into V0, w (K, n))] per tap count, internal row order
    internal: np.ndarray  # (V_k,) internal row of each coarse vertex
    faces: np.ndarray   # (F_k, d) coarse faces over internal rows
    normal_taps: list   # [idx (K, n) into faces (F_k = zero pad)] per bucket of coarse vertices
    normal_order: np.ndarray  # (V_k,) row of each internal row in the buckets' concatenation
    rows: list          # [(idx (K, R) internal rows, w (j, K, R), out (R,) output rows)]
    groups: list        # [(gather (S, n) internal rows, table (P' or 3P', S), offset)]


def _buckets(counts) -> list:
    """Indices into ``counts`` (ascending count) in buckets whose counts are within 2x of the
    bucket's smallest: padding every member to the bucket's largest count at most doubles it."""
    counts = np.asarray(counts, np.int64)
    order = np.argsort(counts, kind="stable")
    c = counts[order]
    out, start = [], 0
    while start < len(c):
        stop = int(np.searchsorted(c, 2 * max(int(c[start]), 1), side="right"))
        out.append(order[start:stop])
        start = stop
    return out


def _row_taps(plan: Plan, internal: np.ndarray, small: list) -> list:
    """The coarse vertices' own output points and the points of the ``small`` groups as tap
    rows over the internal coarse rows, in buckets of similar tap counts (zero-padded)."""
    chunks = []     # (output rows (R,), idx (K, R), w (j, K, R))
    stencils = [plan.vertex_stencil] + list(plan.vertex_tangents or ())
    for parts in zip(*(s.tap_groups() for s in stencils)):
        rows, idx, _ = parts[0]
        if any(not (np.array_equal(r, rows) and np.array_equal(i, idx)) for r, i, _ in parts):
            raise AssertionError("vertex tangent stencils do not share the position taps")
        chunks.append((rows.astype(np.int64), internal[idx], np.stack([w for _, _, w in parts])))
    for g in small:
        tab = plan.tables[g.config]
        S = tab.weights.shape[1]
        ctrl = internal[plan.patches.controls[g.patches, :S]]          # (n, S)
        P, n = len(g.rows), len(g.patches)
        ws = [tab.weights] + ([tab.tangent_u, tab.tangent_v] if plan.normals == "limit" else [])
        # Output point offset + r * n + k is table row rows[r] of patch k.
        w = np.stack([np.repeat(t[g.rows].T, n, axis=1) for t in ws])  # (j, S, P n)
        chunks.append((g.offset + np.arange(P * n), np.tile(ctrl.T, (1, P)), w))
    out = []
    for b in _buckets([c[1].shape[0] for c in chunks]):
        K = max(chunks[i][1].shape[0] for i in b)
        pad = [K - chunks[i][1].shape[0] for i in b]
        rows = np.concatenate([chunks[i][0] for i in b])
        idx = np.concatenate([np.pad(chunks[i][1], ((0, k), (0, 0))) for i, k in zip(b, pad)], 1)
        w = np.concatenate([np.pad(chunks[i][2], ((0, 0), (0, k), (0, 0))) for i, k in zip(b, pad)], 2)
        order = np.argsort(rows, kind="stable")
        out.append((idx[:, order], w[:, :, order], rows[order]))
    return out


def _device(plan: Plan) -> _Device:
    taps, order = [], []
    groups = plan.stencil.tap_groups()
    for b in _buckets([idx.shape[0] for _, idx, _ in groups]):
        K = max(groups[i][1].shape[0] for i in b)
        pad = [((0, K - groups[i][1].shape[0]), (0, 0)) for i in b]
        taps.append((np.concatenate([np.pad(groups[i][1], p) for i, p in zip(b, pad)], 1),
                     np.concatenate([np.pad(groups[i][2], p) for i, p in zip(b, pad)], 1)))
        order.extend(groups[i][0] for i in b)
    order = np.concatenate(order)
    Vk = len(order)
    internal = np.empty(Vk, np.int64)
    internal[order] = np.arange(Vk)
    faces = internal[plan.coarse_faces]
    normal_taps, normal_order = [], np.arange(Vk)
    if plan.normals == "shading":
        F = len(faces)
        flat = faces.ravel()
        inc = np.argsort(flat, kind="stable") // faces.shape[1]       # faces by internal vertex
        counts = np.bincount(flat, minlength=Vk)
        off = np.concatenate([[0], np.cumsum(counts)])
        done = []
        for b in _buckets(counts):
            K = max(int(counts[b].max()), 1)
            slot = off[b][None, :] + np.arange(K)[:, None]
            valid = np.arange(K)[:, None] < counts[b][None, :]
            normal_taps.append(np.where(valid, inc[np.minimum(slot, len(inc) - 1)], F))
            done.append(b)
        normal_order = np.empty(Vk, np.int64)
        normal_order[np.concatenate(done)] = np.arange(Vk)
    small, groups = [], []
    for g in plan.groups:
        tab = plan.tables[g.config]
        S = tab.weights.shape[1]
        if g.size * S <= SMALL_GROUP_TAPS:
            small.append(g)
            continue
        gather = internal[plan.patches.controls[g.patches, :S]].T
        w = tab.weights[g.rows]
        if plan.normals == "limit":
            w = np.concatenate([w, tab.tangent_u[g.rows], tab.tangent_v[g.rows]])
        groups.append((gather, w, g.offset))
    return _Device(taps, internal, faces, normal_taps, normal_order,
                   _row_taps(plan, internal, small), groups)


def _coarse(dev: _Device, v: jax.Array):
    """Coarse positions (V_k, 3) in internal order and 1 / their scale."""
    p1 = jnp.concatenate([_taps(v, idx, w) for idx, w in dev.taps])
    inv_s = 1.0 / jnp.maximum(jnp.max(jnp.abs(p1)), jnp.finfo(v.dtype).tiny)
    return p1, inv_s


def _sources(plan: Plan, dev: _Device, v: jax.Array):
    """The tap rows' output points and a function computing each large group's.

    Returns ([(output rows (R,), positions (R, 3), normals (R, 3) or None) per tap bucket],
    group) where ``group(i)`` -> (positions, normals, first element of its gather) of group
    ``i`` (output rows from its offset on)."""
    p1, inv_s = _coarse(dev, v)
    if plan.normals == "none":
        def position_group(i):
            gather, tab, _ = dev.groups[i]
            x, first = _gather(p1, gather)
            return _dot(jnp.asarray(tab, v.dtype), x).reshape(-1, 3), None, first

        return [(rows, _taps(p1, idx, w)[0], None) for idx, w, rows in dev.rows], position_group
    if plan.normals == "limit":
        def limit_group(i):
            gather, tab, _ = dev.groups[i]
            x, first = _gather(p1, gather)
            pos, tu, tv = _dot(jnp.asarray(tab, v.dtype), x).reshape(3, -1, 3)
            return pos, _unit(jnp.cross(tu * inv_s, tv * inv_s)), first

        verts = []
        for idx, w, rows in dev.rows:
            pos, tu, tv = _taps(p1, idx, w)
            verts.append((rows, pos, _unit(jnp.cross(tu * inv_s, tv * inv_s))))
        return verts, limit_group
    n1 = _shading_normals(dev, p1, inv_s)
    pn = jnp.concatenate([p1, n1], axis=1)   # (V_k, 6)
    out_rows = sum(tab.shape[0] * gather.shape[1] for gather, tab, _ in dev.groups)
    shared = out_rows * 6 * v.dtype.itemsize <= SHARED_MATMUL_BYTES

    def shading_group(i):
        gather, tab, _ = dev.groups[i]
        w = jnp.asarray(tab, v.dtype)
        if shared:
            x, first = _gather(pn, gather)
            o = _dot(w, x).reshape(-1, 6)     # (P' n, 6)
            return o[:, :3], _unit(o[:, 3:]), first
        # Apart: a matmul output read by both the positions' and the normals' writes stays
        # alive until both are done, and XLA writes all the positions first.
        xp, first_p = _gather(p1, gather)
        xn, first_n = _gather(n1, gather)
        return _dot(w, xp).reshape(-1, 3), _unit(_dot(w, xn).reshape(-1, 3)), first_p + first_n

    verts = []
    for idx, w, rows in dev.rows:
        o = _taps(pn, idx, w)[0]
        verts.append((rows, o[:, :3], _unit(o[:, 3:])))
    return verts, shading_group


def _write(plan: Plan, dev: _Device, v: jax.Array, out: Subdivided, frame=None) -> Subdivided:
    """One frame (V0, 3) written over ``out``: (N, 3) arrays, or (T, N, 3) arrays and the frame
    index ``frame``. Every output row is written exactly once, so ``out``'s values are never
    read (only its memory is reused)."""
    verts, group = _sources(plan, dev, v)
    lead = () if frame is None else (frame,)

    def put(a, b, row):
        return jax.lax.dynamic_update_slice(a, b.reshape((1,) * len(lead) + b.shape), lead + (row, 0))

    def scatter(a, b, rows):
        # rows: sorted, distinct output rows (host constants); in place like the slices.
        return a.at[lead + (rows,)].set(b, indices_are_sorted=True, unique_indices=True)

    pos, nrm = out
    for rows, p, n in verts:
        pos = scatter(pos, p, rows)
        nrm = nrm if n is None else scatter(nrm, n, rows)
    for i, (_, _, row) in enumerate(dev.groups):
        p, n, first = group(i)
        # The gather's second user (see _gather), overwritten at once.
        pos = put(pos, jnp.zeros((1, 3), v.dtype) * first, row)
        pos = put(pos, p, row)
        nrm = nrm if n is None else put(nrm, n, row)
    return Subdivided(pos, nrm)


def _frames(plan: Plan, vertices: jax.Array, out: Subdivided | None) -> Subdivided:
    """(V0, 3) -> (N, 3), or (T, V0, 3) -> (T, N, 3), written over ``out`` (fresh zeros when
    None). Frames run one after another, each written in place at its index (1.7x faster at 16
    frames than one frames-minor pass, which needs a transposing copy)."""
    dev = _device(plan)
    if out is None:
        shape = vertices.shape[:-2] + (plan.num_vertices, 3)
        out = Subdivided(jnp.zeros(shape, vertices.dtype),
                         None if plan.normals == "none" else jnp.zeros(shape, vertices.dtype))
    if vertices.ndim == 2:
        return _write(plan, dev, vertices, out)
    if vertices.shape[0] == 0:
        return out
    if vertices.shape[0] == 1:
        return _write(plan, dev, vertices[0], out, frame=0)
    return jax.lax.fori_loop(0, vertices.shape[0],
                             lambda t, acc: _write(plan, dev, vertices[t], acc, frame=t), out)


_PROGRAMS: dict[str, object] = {}


def program(platform: str):
    """The jitted evaluation program for ``platform`` (CPU: :data:`CPU_COMPILER_OPTIONS`).

    ``program(p)(plan, vertices, out)``: ``plan`` static, ``out`` (a :class:`Subdivided` or
    None) donated. keep_unused: ``out``'s values are never read (every row is overwritten);
    should XLA see that, jit would prune the argument and the donation with it."""
    fn = _PROGRAMS.get(platform)
    if fn is None:
        opts = CPU_COMPILER_OPTIONS if platform == "cpu" else None
        fn = jax.jit(_frames, static_argnums=0, donate_argnums=2, keep_unused=True,
                     compiler_options=opts)
        _PROGRAMS[platform] = fn
    return fn


def check_vertex_frames(vertices, rows: int, mismatch: str):
    """Eager checks of per-frame control points: (V, 3) or (T, V, 3) floats, V == ``rows``,
    finite and (float64 without x64) within float32's range when concrete; tracers pass through.
    ``mismatch`` completes the message "vertices has n rows but ...". Returns a JAX array of the
    input's rank. Shared by evaluate and substitute."""
    shape = tuple(np.shape(vertices))
    if len(shape) not in (2, 3) or shape[-1] != 3:
        raise InputError(f"vertices must be (V, 3) or (T, V, 3), got shape {shape}")
    if shape[-2] != rows:
        raise InputError(f"vertices has {shape[-2]} rows but {mismatch}")
    dtype = np.dtype(vertices.dtype if hasattr(vertices, "dtype") else np.asarray(vertices).dtype)
    if dtype.kind != "f":
        raise InputError(f"vertices must be floating point, got dtype {dtype}")
    if not isinstance(vertices, jax.core.Tracer):
        host = np.asarray(vertices)
        finite = np.isfinite(host)
        if not finite.all():
            bad = np.argwhere(~finite)[0]
            raise InputError(f"vertices contain NaN or inf at index {tuple(int(b) for b in bad)}")
        if dtype == np.float64 and not jax.config.jax_enable_x64 and host.size:
            big = np.abs(host) > np.finfo(np.float32).max
            if big.any():
                bad = np.argwhere(big)[0]
                raise InputError(f"vertices at index {tuple(int(b) for b in bad)} ({host[tuple(bad)]:.3g}) "
                                 "is beyond float32's range (enable jax_enable_x64 for float64)")
    return jnp.asarray(vertices)


def _check_out(out, shape, dtype, normals: str) -> None:
    if not isinstance(out, Subdivided):
        raise InputError(f"out must be a jaxrtg.subdiv.Subdivided (a previous result), got "
                         f"{type(out).__name__}")
    for name, a in zip(Subdivided._fields, out):
        if name == "normals" and a is None and normals == "none":
            continue
        if not isinstance(a, jax.Array):
            raise InputError(f"out.{name} must be a jax.Array, got {type(a).__name__}")
        if isinstance(a, jax.core.Tracer):
            raise InputError(f"out.{name} is a tracer: out= donates memory, which a traced "
                             "call cannot; call evaluate without out= inside jit")
        if a.is_deleted():
            raise InputError(f"out.{name} has been deleted (donated to an earlier call?): pass "
                             "the latest result")
        if tuple(a.shape) != shape or a.dtype != dtype:
            raise InputError(f"out.{name} is {tuple(a.shape)} {a.dtype}, but these vertices "
                             f"need {shape} {dtype}")
    if out.positions is out.normals:
        raise InputError("out.positions and out.normals are the same array: pass two buffers")


def evaluate(plan: Plan, vertices, *, out: Subdivided | None = None) -> Subdivided:
    """Subdivided positions and unit normals of ``vertices`` under ``plan`` (jit; vmap/grad ok).

    ``out``, a previous result of the same shape and dtype, is **donated**: the new result is
    written into its memory and its arrays are deleted by the call (using them afterwards raises
    ``RuntimeError: Array has been deleted``). On CPU, fresh output memory above glibc's mmap
    threshold is page-faulted on every call, which at large levels costs more than the
    evaluation, so an animation loop passes the previous frame back::

        out = None
        for V in frames:
            out = jaxrtg.subdiv.evaluate(plan, V, out=out)   # out: the previous frame, consumed
            draw(out)                                         # use it before the next call

    Values are the same bit for bit with and without ``out``. Inside another ``jax.jit`` /
    ``vmap`` / ``grad`` trace ``out`` cannot be donated: call without it there.

    Args:
        plan: from :func:`jaxrtg.subdiv.plan`.
        vertices: (V0, 3) or (T, V0, 3) float32 or float64 control points (any units).
        out: None, or a :class:`Subdivided` of (N, 3) / (T, N, 3) arrays of the vertices' dtype.

    Returns:
        :class:`Subdivided` with ``positions`` (units of ``vertices``) and unit ``normals`` of
        shape (N, 3) or (T, N, 3), N = ``plan.num_vertices``, the dtype of ``vertices``.

    Raises:
        InputError: not a plan, wrong shape, a vertex count other than the plan's, a non-float
            dtype, NaN or inf coordinates, float64 values beyond float32's range without x64
            (checked when the values are concrete); ``out`` not a live result of the right
            shape and dtype.

    Example:
        >>> import jaxrtg
        >>> m = jaxrtg.mesh.octahedron()
        >>> p = jaxrtg.subdiv.plan(m.faces, level=2)
        >>> out = jaxrtg.subdiv.evaluate(p, m.vertices)
        >>> out = jaxrtg.subdiv.evaluate(p, m.vertices, out=out)   # reuses out's memory
        >>> out.normals.shape
        (66, 3)
    """
    if not isinstance(plan, Plan):
        raise InputError(f"plan must be a jaxrtg.subdiv.Plan, got {type(plan).__name__}")
    v = check_vertex_frames(vertices, plan.num_input_vertices,
                            f"the plan was built for {plan.num_input_vertices} input vertices")
    if isinstance(v, jax.core.Tracer):
        if out is not None:
            raise InputError("out= donates memory, which a traced call (inside jit, vmap or "
                             "grad) cannot: call evaluate without out= there")
        return _frames(plan, v, None)
    shape = v.shape[:-2] + (plan.num_vertices, 3)
    if out is not None:
        _check_out(out, shape, v.dtype, plan.normals)
    else:
        # Fresh zeros, donated like a previous result: the same compiled program serves the
        # first frame and the frame loop (one compile, not two).
        dev = v.sharding
        out = Subdivided(jnp.zeros(shape, v.dtype, device=dev),
                         None if plan.normals == "none" else jnp.zeros(shape, v.dtype, device=dev))
    platform = next(iter(v.devices())).platform
    return program(platform)(plan, v, out)
