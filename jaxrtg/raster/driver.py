"""The host driver of the rasterizer: :func:`rasterize` plans, pads, checks a donated ``out``,
runs the kernel (:mod:`jaxrtg.raster.kernel`) and retries with grown capacities on overflow."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import CapacityError, InputError
from jaxrtg.raster.kernel import GBuffer, _raster_jit
from jaxrtg.raster.patterns import sample_offsets
from jaxrtg.raster.plan import check_inputs, compute_dtype, plan_checked


def _check_out(out, image: tuple, batch: tuple, dtype) -> None:
    """``out`` must be a live, concrete GBuffer of exactly the shapes this call returns: ``image``
    (H, W, S), ``batch`` () or (B,) of stacked cameras, ``dtype`` of depth and bary."""
    if not isinstance(out, GBuffer):
        raise InputError(f"out must be a jaxrtg.raster.GBuffer (a previous result), got {type(out).__name__}")
    hws = tuple(batch) + tuple(image)
    want = {"tri_id": (hws, jnp.int32), "depth": (hws, dtype), "bary": (hws + (3,), dtype),
            "sample_offsets": ((image[2], 2), jnp.float32)}
    for name, (shape, kind) in want.items():
        a = getattr(out, name)
        if not isinstance(a, jax.Array) or isinstance(a, jax.core.Tracer):
            raise InputError(f"out.{name} must be a concrete jax.Array (out= donates memory, which a traced "
                             f"call cannot), got {type(a).__name__}")
        if a.is_deleted():
            raise InputError(f"out.{name} has been deleted (donated to an earlier call?): pass the latest result")
        if tuple(a.shape) != shape or a.dtype != kind:
            raise InputError(f"out.{name} is {tuple(a.shape)} {a.dtype}, but this call returns {shape} "
                             f"{jnp.dtype(kind)}")


def rasterize(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid",
              cull_backfaces: bool = False, min_capacity: int = 0, min_faces: int = 64,
              out: GBuffer | None = None) -> GBuffer:
    """Rasterize triangles into per-sample ids, depths and barycentrics.

    Args:
        vertices: (V, 3) world positions (float64 input is computed in float32 unless
            ``jax_enable_x64`` is on).
        faces: (F, 3) integer vertex indices; counter-clockwise on screen is front facing.
        camera: a :class:`~jaxrtg.scene.Camera`, or cameras stacked with
            :func:`~jaxrtg.scene.stack_cameras` (adds a leading (B,) axis to the output).
        spp: samples per pixel (a perfect square for ``"grid"`` and ``"rotated"``).
        pattern: ``"grid"``, ``"rotated"`` or ``"halton"`` (see :mod:`jaxrtg.raster.patterns`).
        cull_backfaces: ignore triangles that are clockwise on screen.
        min_capacity, min_faces: lower bounds for the pair-list capacity and for the padded
            mesh size (see :func:`~jaxrtg.raster.plan_raster`): many small inputs then share
            one compiled kernel.
        out: a previous result of the same shapes (same image size, spp and camera batch),
            **donated**: the new G-buffer is written into its memory and ``out`` is consumed
            (its arrays are deleted; use the returned one). A frame loop
            ``g = rasterize(..., out=g)`` then touches no fresh output memory (at 1280x720,
            16 spp, 295 MB a call, whose page faults cost about a third of the kernel's time
            on CPU: ``benchmarks/raster.py``). Checked before any work; the same compiled kernel
            is not shared with ``out=None`` calls (one more compile).

    Returns:
        :class:`GBuffer`. A sample is covered when it lies strictly inside a triangle or on an
        edge that the top-left rule gives to it, and its depth is in [near, far] (the part of a
        triangle in front of ``near`` is clipped away exactly, per sample). The nearest triangle
        wins; exact depth ties go to the smaller triangle index.

    Raises:
        InputError: bad shapes, NaN/inf vertices, out-of-range faces, unsupported spp/pattern,
            an ``out`` of other shapes or already consumed.

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> g = rasterize(np.array([[-1., -1, 0], [1, -1, 0], [0, 1, 0]]), [[0, 1, 2]], cam, spp=4)
        >>> g.tri_id.shape, int(g.tri_id[12, 16, 0])
        ((24, 32, 4), 0)
    """
    v, f, n, batched = check_inputs(vertices, faces, camera, spp, pattern, cull_backfaces)
    if out is not None:  # refused before the plan's jitted pass, let alone the kernel
        _check_out(out, (int(camera.height), int(camera.width), n), np.shape(camera.eye)[:1] if batched else (),
                   compute_dtype(v))
    plan, vp, fp, dtype = plan_checked(v, f, camera, n, batched, cull_backfaces, min_capacity, min_faces)
    vj, fj = jnp.asarray(vp, dtype), jnp.asarray(fp)
    offsets = jnp.asarray(sample_offsets(plan.spp, pattern=pattern), dtype)
    for _ in range(4):
        g, overflow = _raster_jit(plan, vj, fj, camera, offsets, jnp.asarray(bool(cull_backfaces)),
                                  batched=batched, out=out)
        if not bool(overflow):
            return g
        out = None if out is None else g  # the consumed out's memory now holds g: donate it again
        plan = plan.grown()  # only reachable if the plan's count differs from the kernel's
    raise CapacityError(f"rasterizer pair lists overflowed after 4 retries (plan {plan})")
