"""Sample patterns: where the S samples of a pixel lie, as offsets in [0, 1)^2.

Sample ``s`` of pixel (x, y) is at continuous pixel coordinates ``(x + ox[s], y + oy[s])``
(pixel (x, y) covers [x, x+1) x [y, y+1), y down; see :mod:`jaxrtg.scene.camera`).

- ``"grid"``: an n x n regular grid at cell centres; ``spp = n**2``.
- ``"rotated"``: a rotated grid (RGSS generalised). For ``spp = n**2`` the samples form the
  square lattice spanned by (n, 1)/spp and (-1, n)/spp, i.e. an n x n grid rotated by atan(1/n);
  every row and every column of the spp x spp subgrid holds exactly one sample (n-rooks).
  For spp = 4 this is the classic RGSS / Direct3D 4x pattern
  {(.375, .125), (.875, .375), (.125, .625), (.625, .875)}.
- ``"halton"``: the Halton sequence in bases (2, 3), starting at index 1 (index 0 is the pixel
  corner, which lies on pixel-aligned edges); any spp >= 1.

The offsets are computed in float64 and are exact binary fractions for grid/rotated with
power-of-two n; the rasterizer casts them to its working dtype.
"""

from __future__ import annotations

import math

import numpy as np

from jaxrtg.errors import InputError

PATTERNS = ("grid", "rotated", "halton")

#: Largest supported samples per pixel (keeps H*W*S indices far below 2**31 at 4K).
MAX_SPP = 256


def _radical_inverse(i: int, base: int) -> float:
    inv, f, r = 1.0 / base, 1.0 / base, 0.0
    while i > 0:
        r += (i % base) * f
        i //= base
        f *= inv
    return r


def check_pattern(spp, pattern) -> int:
    """Validate ``(spp, pattern)``; returns spp as int. Raises InputError naming the problem."""
    if pattern not in PATTERNS:
        raise InputError(f"unknown sample pattern {pattern!r}; choose one of {PATTERNS}")
    if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)):
        raise InputError(f"spp must be an integer, got {spp!r}")
    spp = int(spp)
    if not (1 <= spp <= MAX_SPP):
        raise InputError(f"spp must be in [1, {MAX_SPP}], got {spp}")
    if pattern in ("grid", "rotated"):
        n = math.isqrt(spp)
        if n * n != spp:
            raise InputError(f"pattern {pattern!r} needs spp to be a perfect square (1, 4, 9, 16, ...), got {spp}")
    return spp


def sample_offsets(spp: int, *, pattern: str = "grid") -> np.ndarray:
    """(spp, 2) float64 sample offsets in [0, 1)^2 for ``pattern``.

    Example:
        >>> sample_offsets(4, pattern="rotated").tolist()
        [[0.375, 0.125], [0.875, 0.375], [0.125, 0.625], [0.625, 0.875]]
    """
    spp = check_pattern(spp, pattern)
    if pattern == "halton":
        k = np.arange(1, spp + 1)
        return np.array([[_radical_inverse(int(i), 2), _radical_inverse(int(i), 3)] for i in k])
    n = math.isqrt(spp)
    i, j = np.divmod(np.arange(spp), n)  # sample k = i * n + j
    if pattern == "grid":
        return np.stack([(j + 0.5) / n, (i + 0.5) / n], axis=1)
    return np.stack([(j * n + (n - 1 - i) + 0.5) / spp, (i * n + j + 0.5) / spp], axis=1)
