"""Output sizes in closed form and the plan's memory estimate, checked before any work.

:func:`output_size` counts the output vertices and faces of L uniform steps from the input's
vertex, edge, face and corner counts. :func:`check_memory` refuses a level whose plan would not
fit in the memory budget (half the physical memory, or ``JAXRTG_MEMORY_BUDGET`` bytes): the
estimate is a measured upper bound of the process's peak growth while planning and evaluating
one float32 frame (``benchmarks/subdiv_memory.py`` measures it with ``getrusage``).
"""

from __future__ import annotations

import os

import numpy as np

from jaxrtg.errors import InputError

#: Peak bytes per output vertex and per output face while planning and evaluating one frame,
#: upper bounds of the measurements in ``benchmarks/results/subdiv_memory.md``.
BYTES_PER_VERTEX = 400
BYTES_PER_FACE = 160
#: Bytes independent of the output size: the first evaluate's compile and runtime buffers (the
#: small cases of the measurements grow by up to ~150 MB more than their per-output terms).
BASE_BYTES = 256 << 20


def output_size(num_vertices: int, num_edges: int, num_faces: int, num_corners: int,
                scheme: str, level: int) -> tuple[int, int]:
    """(output vertices, output faces) of ``level`` uniform steps (nothing allocated).

    The first step gives, for loop, V + E vertices, 2E + 3F edges and 4F triangles; for catmark
    and bilinear V + F + E vertices, 2E + C edges and C quads (C corners); each later step on
    quads (V, E, F) -> (V + E + F, 2E + 4F, 4F), on triangles (V + E, 2E + 3F, 4F).
    """
    V, E, F, C = (int(x) for x in (num_vertices, num_edges, num_faces, num_corners))
    if scheme == "loop":
        V, E, F = V + E, 2 * E + 3 * F, 4 * F
    else:
        V, E, F = V + F + E, 2 * E + C, C
    for _ in range(int(level) - 1):
        if scheme == "loop":
            V, E, F = V + E, 2 * E + 3 * F, 4 * F
        else:
            V, E, F = V + E + F, 2 * E + 4 * F, 4 * F
    return V, F


def memory_budget() -> int:
    """Bytes a plan may use: ``JAXRTG_MEMORY_BUDGET`` or half the physical memory."""
    env = os.environ.get("JAXRTG_MEMORY_BUDGET")
    if env:
        text = env.strip().lower()
        for suffix, mult in (("gib", 1 << 30), ("mib", 1 << 20), ("kib", 1 << 10), ("g", 1 << 30),
                             ("m", 1 << 20), ("k", 1 << 10)):
            if text.endswith(suffix):
                return int(float(text[:-len(suffix)]) * mult)
        return int(float(text))
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def estimate(num_out_vertices: int, num_out_faces: int) -> int:
    """Upper bound of the peak memory growth of planning and evaluating one float32 frame."""
    return int(BASE_BYTES + BYTES_PER_VERTEX * num_out_vertices + BYTES_PER_FACE * num_out_faces)


def check_memory(f: np.ndarray, sizes: np.ndarray, nv: int, *, scheme: str, level: int,
                 normals: str) -> None:
    """InputError when the plan of this level would exceed :func:`memory_budget`."""
    valid = np.arange(f.shape[1])[None, :] < sizes[:, None]
    idx = np.arange(f.shape[1])[None, :]
    nxt = np.where(idx + 1 < sizes[:, None], idx + 1, 0)
    a, b = f[valid], np.take_along_axis(f, nxt, 1)[valid]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    num_edges = len(np.unique(lo * max(nv, 1) + hi))
    n_out, f_out = output_size(nv, num_edges, len(f), int(sizes.sum()), scheme, level)
    need = estimate(n_out, f_out)
    budget = memory_budget()
    if need > budget:
        raise InputError(
            f"level {level} output would need about {need / 2**30:.2f} GiB ({n_out:,} vertices, "
            f"{f_out:,} faces), more than the memory budget of {budget / 2**30:.2f} GiB "
            "(half the physical memory, or JAXRTG_MEMORY_BUDGET bytes)")
