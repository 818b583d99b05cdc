"""Would ``rasterize(out=)`` pay? The kernel with and without the previous output donated.

The icosphere of ``benchmarks/raster.py`` at 1280x720, 16 spp: the kernel as ``rasterize`` runs it
(fresh output buffers) against a jit of the same kernel that takes the previous frame's
``GBuffer`` as a donated argument (XLA writes the outputs into its memory), called alternately in
one process, medians of 7 calls per round. Both give the same G-buffer (checked bit for bit).

    python -m benchmarks.raster_donation [--rounds 2]
"""

from __future__ import annotations

import argparse
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.harness import Report, time_call
from benchmarks.raster import scenes
from jaxrtg.raster import kernel as K
from jaxrtg.raster.patterns import sample_offsets
from jaxrtg.raster.plan import pad_mesh, plan_raster


@functools.partial(jax.jit, static_argnames=("plan",), donate_argnames=("out",))
def _donated(plan, vertices, faces, camera, offsets, cull, out):
    del out  # donated only: its buffers take the outputs
    return K._raster_one(plan, vertices, faces, camera, offsets, cull)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    _, v, f, cam, _ = scenes()[0]
    plan = plan_raster(v, f, cam, spp=16, pattern="grid")
    vp, fp = pad_mesh(np.asarray(v), np.asarray(f, np.int32), plan.num_vertices, plan.num_faces)
    inputs = (jnp.asarray(vp, jnp.float32), jnp.asarray(fp), cam,
              jnp.asarray(sample_offsets(16, pattern="grid"), jnp.float32), jnp.asarray(False))
    fresh = lambda: K._raster_jit(plan, *inputs, batched=False)  # noqa: E731
    g, _ = fresh()
    state = [jax.tree.map(lambda a: a + 0, g)]

    def donated():
        state[0], overflow = _donated(plan, *inputs, state[0])
        return state[0], overflow

    report = Report("raster_donation", "rasterize with fresh outputs vs the previous output donated (icosphere, "
                    "1280x720, 16 spp)", ["round", "fresh ms", "donated ms", "fresh / donated"])
    load0 = os.getloadavg()[0]
    for r in range(args.rounds):
        a, b = time_call(fresh, repeat=7).ms(), time_call(donated, repeat=7).ms()
        report.add(round=r + 1, **{"fresh ms": a, "donated ms": b, "fresh / donated": a / b})
    same = all(bool(jnp.array_equal(x, y)) for x, y in zip(jax.tree.leaves(g), jax.tree.leaves(state[0])))
    report.note(f"Same G-buffer bit for bit: {same}. Medians of 7 calls after a warm-up call, alternating per round.")
    report.note(f"Load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores.")
    report.write()
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
