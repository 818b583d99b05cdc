"""Labelled figures for comparing anti-aliasing methods: renders, error maps, shaded-sample heat maps.

Every figure names its columns (the method) and rows (what the panel shows, with the value range
of each colour map) and draws a colour bar beside each heat map row, so that a picture can be
read on its own. Text is drawn with OpenImageIO's built-in font.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.image import colormap, error_map, to_display

WHITE, BLACK = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)


def draw_text(img: np.ndarray, x: int, y: int, text: str, *, size: int = 16, color=BLACK) -> np.ndarray:
    """``img`` (H, W, 3) float32 with ``text`` drawn, its baseline at (x, y) pixels (a new array)."""
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(np.ascontiguousarray(img, np.float32))
    oiio.ImageBufAlgo.render_text(buf, int(x), int(y), text, int(size), "", tuple(float(c) for c in color))
    return np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(img.shape).astype(np.float32)


def colorbar(height: int, *, vmin: float, vmax: float, label: str, width: int = 14, size: int = 14) -> np.ndarray:
    """A vertical 'inferno' colour bar (vmax at the top) with its two end values and a label to its
    right, on white: (height, width + text, 3) float32."""
    ramp = colormap(np.linspace(vmax, vmin, height)[:, None] * np.ones((1, width)), vmin=vmin, vmax=vmax)
    text_w = 8 + size * max(len(label), len(f"{vmax:g}"), len(f"{vmin:g}")) * 6 // 10
    panel = np.ones((height, width + text_w, 3), np.float32)
    panel[:, :width] = ramp
    panel = draw_text(panel, width + 4, size, f"{vmax:g}", size=size)
    panel = draw_text(panel, width + 4, height - 3, f"{vmin:g}", size=size)
    return draw_text(panel, width + 4, height // 2 + size // 3, label, size=size)


def labelled_grid(rows: list[list[np.ndarray]], *, col_labels, row_labels, bars=None, title: str | None = None,
                  gap: int = 4, size: int = 16) -> np.ndarray:
    """Panels (each (h, w, 3) in [0, 1], one size) in a grid on white, column labels above, row
    labels on the left, optional colour bars (``bars[r]``: an array from :func:`colorbar` or None)
    right of row r, and an optional title line. Returns (H, W, 3) float32."""
    h, w = rows[0][0].shape[:2]
    ncol = len(rows[0])
    label_w = 12 + size * max(len(s) for s in row_labels) * 6 // 10
    bar_w = max([b.shape[1] for b in bars or [] if b is not None] + [0])
    top = (size + 8) * (2 if title else 1)
    width = label_w + ncol * (w + gap) + (bar_w + gap if bar_w else 0)
    canvas = np.ones((top + len(rows) * (h + gap), width, 3), np.float32)
    for r, row in enumerate(rows):
        y = top + r * (h + gap)
        for c, panel in enumerate(row):
            x = label_w + c * (w + gap)
            canvas[y:y + h, x:x + w] = np.clip(panel, 0.0, 1.0)
        if bars and bars[r] is not None:
            b = bars[r][:h]
            x = label_w + ncol * (w + gap)
            canvas[y:y + b.shape[0], x:x + b.shape[1]] = b
        canvas = draw_text(canvas, 6, y + h // 2 + size // 3, row_labels[r], size=size)
    for c, name in enumerate(col_labels):
        canvas = draw_text(canvas, label_w + c * (w + gap) + 4, top - 6, name, size=size)
    if title:
        canvas = draw_text(canvas, 6, size + 2, title, size=size)
    return canvas


def comparison_strip(images: dict, reference, heat: dict, *, spp: int, crop=None, exposure: float = 1.0,
                     error_max: float = 0.1, scale: int = 1, title: str | None = None, notes: dict | None = None):
    """(rows, cols, 3) float32 labelled figure: one column per method (named, with ``notes[method]``
    appended, e.g. its PSNR), rows = the render, the error map (mean absolute display error
    against ``reference``, 0 .. ``error_max``) and the shaded samples per pixel (0 .. ``spp``),
    each colour map with its colour bar.

    Args:
        images: {method: (H, W, 3) linear radiance}.
        reference: (H, W, 3) linear ground truth.
        heat: {method: (H, W) shaded samples per pixel}.
        crop: optional (y0, y1, x0, x1) window, applied before ``scale`` (nearest upsampling, so
            that single pixels stay visible).
    """
    y0, y1, x0, x1 = crop if crop is not None else (0, reference.shape[0], 0, reference.shape[1])
    ref = to_display(reference, exposure=exposure)
    up = lambda t: np.kron(t[y0:y1, x0:x1], np.ones((scale, scale, 1))).astype(np.float32)  # noqa: E731
    rows = [[], [], []]
    for method, img in images.items():
        disp = to_display(img, exposure=exposure)
        rows[0].append(up(disp))
        rows[1].append(up(error_map(ref, disp, vmax=error_max)))
        rows[2].append(up(colormap(heat[method], vmin=0, vmax=spp)))
    h = rows[0][0].shape[0]
    bars = [None, colorbar(h, vmin=0.0, vmax=error_max, label="|error|"),
            colorbar(h, vmin=0, vmax=spp, label="samples")]
    cols = [m + (f" {notes[m]}" if notes and m in notes else "") for m in images]
    return labelled_grid(rows, col_labels=cols, bars=bars, title=title,
                         row_labels=["render", f"error 0-{error_max:g}", f"shaded/px 0-{spp}"])
