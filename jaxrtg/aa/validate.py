"""Eager checks of a supersampled G-buffer before any tracing.

A G-buffer is any object with the fields of ``jaxrtg.raster.SceneGBuffer`` (duck-typed, so that
G-buffers read from files written by other renderers work too):

=================  ================  =====================================================
field              shape / dtype     meaning
=================  ================  =====================================================
``tri_id``         (H, W, S) int32   primitive id per sample, -1 where nothing was hit
``material_id``    (H, W, S) int32   material index per sample (ignored where tri_id < 0)
``depth``          (H, W, S) float   view-space depth along the camera axis
``position``       (H, W, S, 3)      world position
``normal``         (H, W, S, 3)      unit shading normal
``uv``             (H, W, S, 2)      texture coordinates
``duv_dx/duv_dy``  (H, W, S, 2)      d(uv)/d(pixel x) and d(uv)/d(pixel y)
``sample_offsets`` (S, 2)            sample positions inside the pixel, in [0, 1)²
``pattern``        str               name of the sample pattern
=================  ================  =====================================================
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError

PER_SAMPLE = {"tri_id": 0, "material_id": 0, "depth": 0, "position": 3, "normal": 3, "uv": 2,
              "duv_dx": 2, "duv_dy": 2}
FIELDS = tuple(PER_SAMPLE) + ("sample_offsets", "pattern")


def gbuffer_shape(g) -> tuple[int, int, int]:
    """(H, W, S) of a G-buffer after checking that every field exists and agrees in shape.

    Raises:
        InputError: a field is missing, a field's sample count differs from ``tri_id``'s, or a
            field has the wrong trailing size.
    """
    missing = [f for f in FIELDS if not hasattr(g, f) or getattr(g, f) is None]
    if missing:
        raise InputError(f"G-buffer lacks fields {missing}; a G-buffer needs {list(FIELDS)}")
    tri = np.shape(g.tri_id)
    if len(tri) != 3:
        raise InputError(f"G-buffer tri_id must be (H, W, S), got shape {tri}")
    h, w, s = tri
    for name, width in PER_SAMPLE.items():
        shape = np.shape(getattr(g, name))
        want = (h, w, s) + ((width,) if width else ())
        if len(shape) >= 3 and shape[:2] == (h, w) and shape[2] != s:
            raise InputError(f"mismatched sample counts: G-buffer {name} has {shape[2]} samples per "
                             f"pixel, tri_id has {s}")
        if shape != want:
            raise InputError(f"G-buffer {name} must have shape {want}, got {shape}")
    off = np.shape(g.sample_offsets)
    if off != (s, 2):
        raise InputError(f"mismatched sample counts: G-buffer sample_offsets has shape {off}, "
                         f"tri_id has {s} samples per pixel (want ({s}, 2))")
    return h, w, s


def check_gbuffer(g, *, values: bool = True) -> tuple[int, int, int]:
    """Check the G-buffer ``g``'s fields and shapes (see :func:`gbuffer_shape`) and, with
    ``values``, that covered samples
    have finite depth, positions and non-zero finite normals.

    Returns:
        (H, W, S).

    Raises:
        InputError: naming the field, pixel (y, x) and sample of the first bad value.

    Example:
        >>> from jaxrtg.raster import gbuffer
        >>> from jaxrtg.scene import cornell_box
        >>> check_gbuffer(gbuffer(cornell_box(width=8, height=6), spp=4))
        (6, 8, 4)
    """
    h, w, s = gbuffer_shape(g)
    if values:
        hit = np.asarray(g.tri_id) >= 0
        for name in ("normal", "depth", "position"):
            a = np.asarray(getattr(g, name))
            bad = ~np.isfinite(a)
            if a.ndim == 4:
                bad = bad.any(axis=-1)
                if name == "normal":
                    bad |= ~(np.sum(a * a, axis=-1) > 0)
            bad &= hit
            if bad.any():
                y, x, k = (int(i) for i in np.argwhere(bad)[0])
                raise InputError(f"G-buffer {name} is NaN, inf or zero at pixel (y={y}, x={x}) "
                                 f"sample {k} ({int(bad.sum())} bad samples)")
    return h, w, s


def as_arrays(g):
    """The G-buffer as a ``jaxrtg.raster.SceneGBuffer`` pytree of jax arrays (int32 ids, float32
    values), whatever object it came as, for the jitted stages (no checks: call
    :func:`check_gbuffer` first)."""
    from jaxrtg.raster import SceneGBuffer

    ints = ("tri_id", "material_id")
    fields = {f: jnp.asarray(getattr(g, f), jnp.int32 if f in ints else jnp.float32)
              for f in tuple(PER_SAMPLE) + ("sample_offsets",)}
    return SceneGBuffer(**fields, pattern=str(getattr(g, "pattern", "unknown")))
