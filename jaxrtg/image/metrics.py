"""Image quality metrics: PSNR, SSIM (scikit-image) and FLIP (flip-evaluator).

All take (reference, test) as (H, W, 3) arrays of the same shape. PSNR and SSIM compare the
numbers given (pass display-encoded images for perceptual comparisons); FLIP takes display-ready
sRGB in [0, 1] for ``hdr=False`` and linear radiance for ``hdr=True``.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.errors import InputError


def _pair(reference, test, name: str) -> tuple[np.ndarray, np.ndarray]:
    ref = np.asarray(reference, dtype=np.float64)
    tst = np.asarray(test, dtype=np.float64)
    if ref.shape != tst.shape:
        raise InputError(f"{name}: reference shape {ref.shape} != test shape {tst.shape}")
    if ref.ndim not in (2, 3):
        raise InputError(f"{name}: images must be (H, W) or (H, W, C), got {ref.shape}")
    if not (np.all(np.isfinite(ref)) and np.all(np.isfinite(tst))):
        raise InputError(f"{name}: images contain NaN or inf")
    return ref, tst


def mse(reference, test) -> float:
    """Mean squared error (float) over all pixels and channels of ``reference`` and ``test``, two
    (H, W) or (H, W, C) arrays of one shape."""
    ref, tst = _pair(reference, test, "mse")
    return float(np.mean((ref - tst) ** 2))


def psnr(reference, test, *, data_range: float = 1.0) -> float:
    """Peak signal-to-noise ratio in dB (float), ``10 log10(data_range² / MSE)``, of ``reference``
    and ``test``, two (H, W) or (H, W, C) arrays of one shape whose values span ``data_range``;
    inf for equal images."""
    err = mse(reference, test)
    return float("inf") if err == 0 else float(10.0 * np.log10(data_range**2 / err))


def ssim(reference, test, *, data_range: float = 1.0) -> float:
    """Mean structural similarity (float in [-1, 1]; scikit-image, Gaussian-free 7×7 windows,
    channels averaged) of ``reference`` and ``test``, two (H, W) or (H, W, C) arrays of one
    shape whose values span ``data_range``."""
    ref, tst = _pair(reference, test, "ssim")
    try:
        from skimage.metrics import structural_similarity
    except ImportError as e:  # pragma: no cover - exercised only without the test extra
        raise ImportError("ssim needs scikit-image: pip install 'jaxrtg[test]'") from e
    kwargs = {"channel_axis": -1} if ref.ndim == 3 else {}
    return float(structural_similarity(ref, tst, data_range=data_range, **kwargs))


def flip(reference, test, *, hdr: bool = False, return_map: bool = False):
    """Mean FLIP error (NVIDIA's perceptual metric, 0 = identical) of ``reference`` and
    ``test``, two (H, W, 3) images; with ``return_map`` also the (H, W) error map. With
    ``hdr=False`` the inputs are sRGB-encoded display values in [0, 1], with ``hdr=True`` linear
    radiance."""
    ref, tst = _pair(reference, test, "flip")
    if ref.ndim != 3 or ref.shape[2] != 3:
        raise InputError(f"flip: images must be (H, W, 3), got {ref.shape}")
    try:
        import flip_evaluator
    except ImportError as e:  # pragma: no cover
        raise ImportError("flip needs flip-evaluator: pip install 'jaxrtg[test]'") from e
    if not hdr:
        ref, tst = np.clip(ref, 0, 1), np.clip(tst, 0, 1)
    err_map, mean, _ = flip_evaluator.evaluate(
        ref.astype(np.float32), tst.astype(np.float32), "HDR" if hdr else "LDR",
        inputsRGB=not hdr, applyMagma=False, computeMeanError=True)
    err_map = np.asarray(err_map).reshape(ref.shape[:2] + (-1,))[..., 0]
    return (float(mean), err_map) if return_map else float(mean)
