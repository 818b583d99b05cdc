"""Image strips for comparing anti-aliasing methods: renders, error maps, shaded-sample heat maps."""

from __future__ import annotations

import numpy as np

from jaxrtg.image import colormap, error_map, to_display


def comparison_strip(images: dict, reference, heat: dict, *, spp: int, crop=None, exposure: float = 1.0,
                     error_max: float = 0.1, scale: int = 1, gap: int = 2) -> np.ndarray:
    """(rows, cols, 3) float32 display image: one column per method, rows = render, error map
    (mean abs. display error vs ``reference``, 0 .. ``error_max``), heat map (shaded samples per
    pixel, 0 .. ``spp``).

    Args:
        images: {method: (H, W, 3) linear radiance}.
        reference: (H, W, 3) linear ground truth.
        heat: {method: (H, W) shaded samples per pixel}.
        crop: optional (y0, y1, x0, x1) window, applied before ``scale`` (nearest upsampling).
    """
    y0, y1, x0, x1 = crop if crop is not None else (0, reference.shape[0], 0, reference.shape[1])
    ref = to_display(reference, exposure=exposure)
    cols = []
    for method, img in images.items():
        disp = to_display(img, exposure=exposure)
        tiles = [disp, error_map(ref, disp, vmax=error_max), colormap(heat[method], vmin=0, vmax=spp)]
        tiles = [np.kron(t[y0:y1, x0:x1], np.ones((scale, scale, 1))) for t in tiles]
        pad = np.ones((gap,) + tiles[0].shape[1:], np.float32)
        cols.append(np.concatenate([tiles[0], pad, tiles[1], pad, tiles[2]], axis=0))
    vpad = np.ones((cols[0].shape[0], gap, 3), np.float32)
    out = [cols[0]]
    for c in cols[1:]:
        out += [vpad, c]
    return np.concatenate(out, axis=1).astype(np.float32)
