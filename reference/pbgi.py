"""NumPy twin of PBGI's gather (``jaxrtg.gi.micro``): every surfel, exact visibility (Embree).

Written to be read and trusted, not to be fast. For a receiver x (unit normal n_x) and surfel j
(position y_j, unit normal n_j, area A_j, outgoing radiance B_j), w = y_j - x, d = |w|:

    E(x) = sum_j B_j · A_j · max(0, n_x · w/d) · max(0, -n_j · w/d) / (d^2 + A_j / pi) · V(x, y_j)

the point-to-disc form factor of a disc of area A_j (pi B A / (pi d^2 + A) on axis: bounded
where a point-to-point 1/d^2 would blow up next to an edge), V from Embree shadow rays (shadow
rays stop short of y_j, so the surfel's own face does not occlude it). Indirect radiance at x is
``albedo / pi · E``.
"""

from __future__ import annotations

import math

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.exact import RayCaster

__all__ = ["brute_force_irradiance"]


def brute_force_irradiance(points, normals, surfel_position, surfel_normal, surfel_area,
                           radiance, caster: RayCaster, *, batch: int = 64) -> np.ndarray:
    """Irradiance (K, C) float64 at receivers from every surfel with exact visibility.

    Args:
        points, normals: (K, 3) receivers and their unit normals.
        surfel_position, surfel_normal: (M, 3) surfels; surfel_area (M,); radiance (M, C) their
            outgoing radiance.
        caster: :class:`jaxrtg.gi.RayCaster` of the scene.
        batch: receivers per Embree call.
    """
    x = np.asarray(points, np.float64)
    nx = np.asarray(normals, np.float64)
    y = np.asarray(surfel_position, np.float64)
    ny = np.asarray(surfel_normal, np.float64)
    a = np.asarray(surfel_area, np.float64)
    b = np.asarray(radiance, np.float64)
    if x.shape != nx.shape or x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"points and normals must be (K, 3), got {x.shape} and {nx.shape}")
    if y.shape != ny.shape or a.shape != (len(y),) or b.shape[0] != len(y):
        raise InputError(f"surfels: position {y.shape}, normal {ny.shape}, area {a.shape}, "
                         f"radiance {b.shape} do not agree")
    out = np.zeros((len(x), b.shape[1]))
    for k0 in range(0, len(x), batch):
        xs, ns = x[k0:k0 + batch], nx[k0:k0 + batch]
        w = y[None] - xs[:, None]                          # (k, M, 3)
        d2 = np.sum(w * w, axis=-1)
        d = np.sqrt(np.maximum(d2, 1e-300))
        cx = np.einsum("kmc,kc->km", w, ns) / d
        cy = -np.einsum("kmc,mc->km", w, ny) / d
        live = (cx > 0) & (cy > 0)
        ki, mi = np.nonzero(live)
        vis = caster.visible(xs[ki], y[mi])
        f = np.zeros(live.shape)
        f[ki, mi] = vis * cx[ki, mi] * cy[ki, mi] * a[mi] / (d2[ki, mi] + a[mi] / math.pi)
        out[k0:k0 + batch] = f @ b
    return out
