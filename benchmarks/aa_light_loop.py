"""The shader's light loop: ``lax.scan`` over light blocks vs the same blocks unrolled (issue 16).

``jaxrtg.aa.shade`` evaluates lights ``light_block`` (64) at a time. Up to
``shading.MAX_UNROLLED_BLOCKS`` blocks are unrolled; this benchmark sets that limit to 0 (the
while loop, as before) and back, in one process, on the same inputs: N random samples under
8 / 64 / 256 / 1024 point lights, Blinn-Phong. Compile (``lower().compile()``) and steady state
(median of ``--repeat`` calls of the compiled function) are reported apart.

Run: ``python -m benchmarks.aa_light_loop`` (about a minute on 2 cores). Writes
``benchmarks/results/aa_light_loop.md`` / ``.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import Report, time_jit  # noqa: E402


def main(argv=None) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxrtg.aa import shading
    from jaxrtg.scene.lights import LightArrays

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    n = args.samples
    rng = np.random.default_rng(0)
    p = jnp.asarray(rng.normal(size=(n, 3)), jnp.float32)
    nrm = rng.normal(size=(n, 3))
    nrm = jnp.asarray(nrm / np.linalg.norm(nrm, axis=-1, keepdims=True), jnp.float32)
    albedo, spec = jnp.full((n, 3), 0.5, jnp.float32), jnp.full((n, 3), 0.2, jnp.float32)
    shininess, eye = jnp.full((n,), 30.0, jnp.float32), jnp.asarray([0.0, 0.0, 5.0], jnp.float32)
    report = Report("aa_light_loop", "Shader light loop: lax.scan over light blocks vs unrolled blocks",
                    ["samples", "lights", "blocks", "variant", "compile s", "steady s", "ns per pair", "max abs diff"])
    keep = shading.MAX_UNROLLED_BLOCKS
    try:
        for count in (8, 64, 256, 1024):
            pos = jnp.asarray(rng.normal(size=(count, 3)) * 3.0, jnp.float32)
            col, dirl = jnp.ones((count, 3), jnp.float32), jnp.zeros((count,), bool)
            outs = {}
            for variant, limit in (("lax.scan loop", 0), ("unrolled", keep)):
                shading.MAX_UNROLLED_BLOCKS = limit  # read at trace time: a fresh jit per variant
                fn = jax.jit(lambda p, q, a, s, h, lp, lc, ld: shading.shade(p, q, eye, a, s, h, LightArrays(lp, lc, ld)))
                compile_s, steady = time_jit(fn, p, nrm, albedo, spec, shininess, pos, col, dirl, repeat=args.repeat)
                outs[variant] = np.asarray(fn(p, nrm, albedo, spec, shininess, pos, col, dirl))
                blocks = -(-count // min(64, count))
                report.add(**{"samples": n, "lights": count, "blocks": blocks,
                              "variant": variant if blocks > 1 else f"{variant} (one block: same program)",
                              "compile s": compile_s, "steady s": steady.median,
                              "ns per pair": steady.median / (n * count) * 1e9,
                              "max abs diff": float(np.max(np.abs(outs[variant] - outs["lax.scan loop"])))})
    finally:
        shading.MAX_UNROLLED_BLOCKS = keep
    load = os.getloadavg()
    report.note(f"Same process, same inputs; steady = median of {args.repeat} calls after compiling; 'max abs diff' "
                f"against the loop variant. Load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
                f"on {os.cpu_count()} cores.")
    report.write()
    print(report.markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
