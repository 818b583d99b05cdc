"""Per-frame evaluation of a subdivision plan: one jit program of (plan, vertices, out).

1. Initial steps M0 -> M_k: per bucket of similar stencil tap counts K (zero-padded), one row
   gather of the K x n taps and one weighted sum over them (XLA:CPU runs every gather as its
   own kernel: K unrolled gathers were K kernels to compile).
2. Coarse normals (``normals="shading"``): face normals (cross products of the positions scaled
   by 1 / max |coordinate|, so that no product overflows or underflows in float32), summed over
   each vertex's incident faces the same way, normalized.
3. Tap rows: the coarse vertices' own output points (short stencils over their stars) and every
   point of the small groups (:data:`~jaxrtg.subdiv.device.SMALL_GROUP_TAPS`), in buckets as in
   step 1, each bucket written by one scatter. Then per remaining configuration group one gather
   of the control points and one dense matmul with the group's table rows (P' x S). With shading
   normals the coarse positions and normals are gathered side by side, (S, n, 6), so one matmul
   gives both while a frame's matmul outputs stay within :data:`SHARED_MATMUL_BYTES`; with limit
   normals the position and two tangent tables are stacked into one (3P' x S) matmul (tap rows:
   three weight sets over the same taps) and the normal is the normalized cross product of the
   (rescaled) tangents.
4. Each group is written at its offset into the welded output with ``dynamic_update_slice``,
   which XLA performs in place; the normals are normalized on the way.

Every value that gathers read (the coarse positions, the coarse normals and both side by side,
the face normals) is written once into a buffer of its own (:func:`_materialize`): fused into
the gathers, it would be recomputed for every gathered row.

The device form of the plan (:mod:`jaxrtg.subdiv.device`: tap buckets, gathers, table rows) is
derived from the plan's host tables while tracing, so the plan holds every table once. Frames are a leading axis: (T, V, 3)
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
from jaxrtg.subdiv.device import _Device, _device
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


def _materialize(x):
    """``x`` written once into a buffer of its own (a scatter over all its rows).

    XLA fuses a cheap producer into each of its consumers, and a gather that fuses its operand
    recomputes it for every gathered row: the coarse positions' initial taps were evaluated about
    14 times per coarse vertex at Catmull-Clark L3, half of a positions frame (A/B: 0.89 ->
    0.51 ms). An optimization barrier does not stop it (XLA:CPU removes barriers before fusion);
    a scatter is never fused into its consumers."""
    rows = np.arange(x.shape[0])
    return jnp.zeros_like(x).at[rows].set(x, indices_are_sorted=True, unique_indices=True)


def _shading_normals(dev, p1, inv_s):
    """(V_k, 3) unit vertex normals of the initial-steps mesh ``p1`` (scaled by ``inv_s``):
    the sum of its incident faces' normals (triangles: edge cross product; quads: diagonals)."""
    f = dev.faces
    q = p1 * inv_s
    if f.shape[1] == 3:
        fn = jnp.cross(q[f[:, 1]] - q[f[:, 0]], q[f[:, 2]] - q[f[:, 0]])
    else:
        fn = jnp.cross(q[f[:, 2]] - q[f[:, 0]], q[f[:, 3]] - q[f[:, 1]])
    fn = _materialize(jnp.concatenate([fn, jnp.zeros((1, 3), p1.dtype)]))   # + padding face
    sums = jnp.concatenate([_taps(fn, idx) for idx in dev.normal_taps])
    return _materialize(_unit(sums[dev.normal_order]))


def _taps(x, idx: np.ndarray, w: np.ndarray | None = None):
    """``sum_t w[:, t] * x[idx[t]]`` for idx (K, R), w (j, K, R): (j, R, C); w None sums the
    rows unweighted: (R, C). One row gather of all K * R rows (XLA:CPU runs every gather
    as a kernel of its own, so K gathers would be K kernels to compile), then the K terms added
    one by one (one fused loop; a multiply + reduce over the taps would become a dot batched
    over the R rows, measured 10x slower)."""
    K, R = idx.shape
    g = x[idx.reshape(-1)].reshape(K, R, x.shape[-1])
    acc = None
    for t in range(K):
        term = g[t] if w is None else jnp.asarray(w[:, t], x.dtype)[..., None] * g[t][None]
        acc = term if acc is None else acc + term
    return acc


def _dot(a, b):
    return jnp.dot(a, b, precision=jax.lax.Precision.HIGHEST)


def _gather(x, idx: np.ndarray):
    """Control points ``x[idx]`` as the matmul operand (S, n * C), and their first element.

    The element is written into the output and overwritten later (:func:`_write`). It gives the
    gather a second user, which keeps XLA from fusing the (S, n, C) -> (S, n * C) reshape into
    the gather's loop (measured 2-4x slower, see docs/subdivision.md)."""
    g = x[idx]
    return g.reshape(idx.shape[0], -1), g[(0,) * g.ndim]


#: Above this many bytes of matmul outputs per frame positions and normals get one matmul each
#: instead of one for both (see docs/subdivision.md, "How evaluate spends its time").
SHARED_MATMUL_BYTES = 16 << 20

#: Compile option of the top-level program on CPU: XLA's memory-optimized schedule writes each
#: matmul output into the output right after computing it, which bounds the temporaries by about
#: one group's output (see docs/subdivision.md). Off the CPU the backend's default is used.
CPU_COMPILER_OPTIONS = {"xla_cpu_scheduler_type": "CPU_SCHEDULER_TYPE_MEMORY_OPTIMIZED"}


def _coarse(dev: _Device, v: jax.Array):
    """Coarse positions (V_k, 3) in internal order and 1 / their scale."""
    p1 = _materialize(jnp.concatenate([_taps(v, idx, w[None])[0] for idx, w in dev.taps]))
    inv_s = 1.0 / jnp.maximum(jnp.max(jnp.abs(p1)), jnp.finfo(v.dtype).tiny)
    return p1, inv_s


def _sources(plan: Plan, dev: _Device, v: jax.Array):
    """The tap rows' output points and a function computing each group's.

    Returns (verts, group, src): verts [(output rows (R,), positions (R, 3), normals (R, 3) or
    None)] per tap bucket; ``group(i, src)`` -> (positions, normals, first element of its
    gather) of group ``i`` (output rows from its offset on); ``src`` = (coarse positions,
    coarse normals, both side by side (V_k, 6)), the last two None without shading normals."""
    p1, inv_s = _coarse(dev, v)
    n1 = _shading_normals(dev, p1, inv_s) if plan.normals == "shading" else None
    src = (p1, n1, None if n1 is None else _materialize(jnp.concatenate([p1, n1], axis=1)))
    out_rows = sum(tab.shape[0] * gather.shape[1] for gather, tab, _ in dev.groups)
    shared = out_rows * 6 * v.dtype.itemsize <= SHARED_MATMUL_BYTES

    def tangent_normals(tu, tv):
        return _unit(jnp.cross(tu * inv_s, tv * inv_s))

    def group(i, src):
        p1, n1, pn = src
        gather, tab, _ = dev.groups[i]
        w = jnp.asarray(tab, v.dtype)
        if plan.normals == "none":
            x, first = _gather(p1, gather)
            return _dot(w, x).reshape(-1, 3), None, first
        if plan.normals == "limit":
            x, first = _gather(p1, gather)
            pos, tu, tv = _dot(w, x).reshape(3, -1, 3)
            return pos, tangent_normals(tu, tv), first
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
        if plan.normals == "none":
            verts.append((rows, _taps(p1, idx, w)[0], None))
        elif plan.normals == "limit":
            pos, tu, tv = _taps(p1, idx, w)
            verts.append((rows, pos, tangent_normals(tu, tv)))
        else:
            o = _taps(src[2], idx, w)[0]
            verts.append((rows, o[:, :3], _unit(o[:, 3:])))
    return verts, group, src


def _write(plan: Plan, dev: _Device, v: jax.Array, out: Subdivided, frame=None) -> Subdivided:
    """One frame (V0, 3) written over ``out``: (N, 3) arrays, or (T, N, 3) arrays and the frame
    index ``frame``. Every output row is written exactly once, so ``out``'s values are never
    read (only its memory is reused)."""
    verts, group, src = _sources(plan, dev, v)
    lead = () if frame is None else (frame,)

    def put(a, b, row):
        return jax.lax.dynamic_update_slice(a, b.reshape((1,) * len(lead) + b.shape), lead + (row, 0))

    def scatter(a, b, rows):
        # rows: sorted, distinct output rows (host constants); in place like the slices.
        return a.at[lead + (rows,)].set(b, indices_are_sorted=True, unique_indices=True)

    pos, nrm = out
    for i, (_, _, row) in enumerate(dev.groups):
        p, n, first = group(i, src)
        # The gather's second user (see _gather), overwritten at once.
        pos = put(pos, jnp.zeros((1, 3), v.dtype) * first, row)
        pos = put(pos, p, row)
        nrm = nrm if n is None else put(nrm, n, row)
    # The scatters last: scattered into fresh zeros (out=None under a trace) first, XLA would
    # materialize the zeros as a temporary of the output's size.
    for rows, p, n in verts:
        pos = scatter(pos, p, rows)
        nrm = nrm if n is None else scatter(nrm, n, rows)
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
    # An Array passes as it is: jnp.asarray of one dispatches a conversion (measured +40 us).
    return vertices if isinstance(vertices, jax.Array) else jnp.asarray(vertices)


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
