"""Image files through OpenImageIO: PNG (8/16-bit) and EXR (float32/float16, named channels).

EXR readers reorder channels (OpenImageIO puts R, G, B, A first, then the rest alphabetically),
so multi-channel images are read back *by name*: ``read(path, channels=[...])``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxrtg.errors import InputError

_FLOAT_FORMATS = {"float": "float", "float32": "float", "half": "half", "float16": "half"}


def _oiio():
    import OpenImageIO as oiio

    return oiio


def read_channels(path) -> tuple[np.ndarray, tuple[str, ...]]:
    """(pixels (H, W, C) float32, channel names) of the image file ``path``, in file order."""
    oiio = _oiio()
    path = Path(path)
    if not path.exists():
        raise InputError(f"image file not found: {path}")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"cannot open image {path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image("float")
        if pixels is None:
            raise InputError(f"cannot read pixels of {path}: {inp.geterror()}")
        names = tuple(spec.channelnames)
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return pixels, names


def read(path, *, channels: list[str] | tuple[str, ...] | None = None) -> np.ndarray:
    """Read an image as (H, W, C) float32 (8-bit files are scaled to [0, 1], not linearized).

    Args:
        path: PNG, EXR or any format OpenImageIO reads.
        channels: names to select, in the order wanted (e.g. ``["N.x", "N.y", "N.z"]``); a name
            that the file lacks raises :class:`jaxrtg.InputError` listing the names it has.

    Example:
        >>> import numpy as np, tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "g.exr")
        >>> write(p, np.ones((2, 3, 2), np.float32), channels=["depth", "id"])
        >>> read(p, channels=["id"]).shape
        (2, 3, 1)
    """
    pixels, names = read_channels(path)
    if channels is None:
        return pixels
    missing = [c for c in channels if c not in names]
    if missing:
        raise InputError(f"{path}: missing channels {missing}; the file has {list(names)}")
    return pixels[..., [names.index(c) for c in channels]]


def write(path, array, *, channels: list[str] | tuple[str, ...] | None = None, dtype: str = "float") -> None:
    """Write ``array``, (H, W) or (H, W, C) pixels, to the file ``path`` (format from its suffix).

    EXR keeps floats (``dtype="float"`` or ``"half"``) and any channel names. PNG and other 8-bit
    formats take values in [0, 1] (clipped) and at most 4 channels; they store the numbers as
    given, so encode linear radiance first with :func:`jaxrtg.image.to_display`. ``channels``
    names the C channels (EXR; default R, G, B, A or Y).
    """
    oiio = _oiio()
    path = Path(path)
    a = np.asarray(array, dtype=np.float32)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[0] < 1 or a.shape[1] < 1 or a.shape[2] < 1:
        raise InputError(f"image to write must be (H, W) or (H, W, C), got shape {np.shape(array)}")
    h, w, c = a.shape
    if channels is not None:
        channels = list(channels)
        if len(channels) != c or len(set(channels)) != c:
            raise InputError(f"{c} channels need {c} distinct names, got {channels}")
    suffix = path.suffix.lower()
    if suffix == ".exr":
        if dtype not in _FLOAT_FORMATS:
            raise InputError(f"EXR dtype must be one of {sorted(_FLOAT_FORMATS)}, got {dtype!r}")
        fmt = _FLOAT_FORMATS[dtype]
    else:
        if c > 4:
            raise InputError(f"{suffix or path.name} holds at most 4 channels, got {c}; use .exr")
        if not np.all(np.isfinite(a)):
            raise InputError(f"{path.name}: NaN or inf pixels cannot be written to {suffix}")
        a = np.clip(a, 0.0, 1.0)
        fmt = "uint8"
    spec = oiio.ImageSpec(w, h, c, fmt)
    if channels is not None:
        spec.channelnames = tuple(channels)
    elif c == 1:
        spec.channelnames = ("Y",)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise InputError(f"no image writer for {path}: {oiio.geterror()}")
    try:
        if not out.open(str(path), spec):
            raise InputError(f"cannot open {path} for writing: {out.geterror()}")
        if not out.write_image(np.ascontiguousarray(a)):
            raise InputError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()
