"""Supersampled G-buffers as multi-channel OpenEXR files, so G-buffers from other renderers can be used.

Layout: one float32 EXR of W × H pixels with one channel per (sample, field component), named
``S{s:02d}.{field}``: for sample s,

=============================  =========================================
channels                       field
=============================  =========================================
``S03.id``                     primitive id (float; -1 = background)
``S03.material``               material id (float; -1 = background)
``S03.Z``                      depth along the view axis (inf = background)
``S03.P.x`` ``.y`` ``.z``      world position
``S03.N.x`` ``.y`` ``.z``      shading normal
``S03.uv.u`` ``.v``            texture coordinates
``S03.duvdx.u`` ``.v``         d(uv)/d(pixel x)
``S03.duvdy.u`` ``.v``         d(uv)/d(pixel y)
=============================  =========================================

The header holds ``jaxrtg:sample_offsets`` (2S floats, x0 y0 x1 y1 ...) and
``jaxrtg:pattern``. Ids are stored as float32, exact below 2**24. Readers reorder EXR channels,
so :func:`read_gbuffer` selects every channel by name.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from jaxrtg.aa.validate import gbuffer_shape
from jaxrtg.errors import InputError

#: (G-buffer field, channel suffixes) in file order; a scalar field has one unnamed component.
LAYOUT = (
    ("tri_id", "id", ("",)),
    ("material_id", "material", ("",)),
    ("depth", "Z", ("",)),
    ("position", "P", (".x", ".y", ".z")),
    ("normal", "N", (".x", ".y", ".z")),
    ("uv", "uv", (".u", ".v")),
    ("duv_dx", "duvdx", (".u", ".v")),
    ("duv_dy", "duvdy", (".u", ".v")),
)
_SAMPLE = re.compile(r"^S(\d+)\.(.+)$")


def channel_names(spp: int) -> list[str]:
    """All channel names of an spp-sample G-buffer, in file order."""
    return [f"S{s:02d}.{name}{c}" for s in range(spp) for _, name, comps in LAYOUT for c in comps]


def write_gbuffer(path, g) -> None:
    """Write the G-buffer ``g`` (``SceneGBuffer`` or any object with its fields) to the EXR
    file ``path``.

    Raises:
        InputError: malformed G-buffer, ids that float32 cannot hold exactly, or a write failure.

    Example:
        >>> write_gbuffer("g.exr", jaxrtg.raster.gbuffer(scene, spp=4))   # doctest: +SKIP
    """
    import OpenImageIO as oiio

    h, w, s = gbuffer_shape(g)
    planes = []
    for k in range(s):
        for field, _, comps in LAYOUT:
            a = np.asarray(getattr(g, field))[:, :, k]
            planes.append(a[..., None] if len(comps) == 1 else a)
    ids = np.asarray(g.tri_id)
    if ids.size and np.abs(ids).max() >= 2**24:
        raise InputError(f"primitive ids up to {int(np.abs(ids).max())} do not fit a float32 channel exactly")
    pixels = np.ascontiguousarray(np.concatenate(planes, axis=-1), np.float32)
    spec = oiio.ImageSpec(w, h, pixels.shape[-1], "float")
    spec.channelnames = tuple(channel_names(s))
    spec.attribute("jaxrtg:sample_offsets", " ".join(repr(float(v)) for v in np.asarray(g.sample_offsets).ravel()))
    spec.attribute("jaxrtg:pattern", str(getattr(g, "pattern", "unknown")))
    spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise InputError(f"cannot write G-buffer {path}: {oiio.geterror()}")
    try:
        if not out.write_image(pixels):
            raise InputError(f"cannot write G-buffer {path}: {out.geterror()}")
    finally:
        out.close()


def read_gbuffer(path):
    """Read the G-buffer EXR at ``path`` (see the module docstring) as a
    ``jaxrtg.raster.SceneGBuffer``.

    Raises:
        InputError: unreadable file; missing channels (named); samples with different channel
            sets or a sample count that differs from ``jaxrtg:sample_offsets``; missing offsets.

    Example:
        >>> g = read_gbuffer("g.exr")                                     # doctest: +SKIP
        >>> g.normal.shape                                                # doctest: +SKIP
        (72, 96, 4, 3)
    """
    import OpenImageIO as oiio
    import jax.numpy as jnp

    from jaxrtg.image import read_channels
    from jaxrtg.raster import SceneGBuffer

    path = Path(path)
    if not path.exists():
        raise InputError(f"G-buffer file not found: {path}")
    pixels, names = read_channels(path)
    names = list(names)
    inp = oiio.ImageInput.open(str(path))  # header attributes (read_channels gives pixels only)
    spec = inp.spec()
    offsets_attr = spec.getattribute("jaxrtg:sample_offsets")
    pattern = spec.getattribute("jaxrtg:pattern") or "unknown"
    inp.close()
    samples = sorted({int(m.group(1)) for n in names if (m := _SAMPLE.match(n))})
    if not samples:
        raise InputError(f"{path}: no per-sample channels (S00.N.x ...); the file has {names[:8]}...")
    s = max(samples) + 1
    wanted = channel_names(s)
    missing = [n for n in wanted if n not in names]
    if missing:
        raise InputError(f"{path}: missing G-buffer channels {missing[:8]}"
                         f"{' ...' if len(missing) > 8 else ''} ({len(missing)} of {len(wanted)})")
    if offsets_attr is None:
        raise InputError(f"{path}: missing header attribute 'jaxrtg:sample_offsets'")
    offsets = np.array([float(v) for v in str(offsets_attr).split()], np.float32)
    if offsets.size != 2 * s:
        raise InputError(f"{path}: mismatched sample counts: channels hold {s} samples per pixel, "
                         f"'jaxrtg:sample_offsets' has {offsets.size // 2}")
    index = {n: i for i, n in enumerate(names)}
    fields = {}
    for field, name, comps in LAYOUT:
        cols = [[index[f"S{k:02d}.{name}{c}"] for c in comps] for k in range(s)]
        a = pixels[..., np.asarray(cols)]  # (H, W, S, C)
        fields[field] = a[..., 0] if len(comps) == 1 else a
    for f in ("tri_id", "material_id"):
        fields[f] = jnp.asarray(np.rint(fields[f]).astype(np.int32))
    arrays = {k: (v if k in ("tri_id", "material_id") else jnp.asarray(v)) for k, v in fields.items()}
    return SceneGBuffer(**arrays, sample_offsets=jnp.asarray(offsets.reshape(s, 2)), pattern=str(pattern))
