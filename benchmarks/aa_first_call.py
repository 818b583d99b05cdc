"""First-call latency of the public aa and raster functions, each group in a fresh process.

A first call traces and compiles every program the function runs (nothing is cached between
processes unless ``JAXRTG_COMPILATION_CACHE`` is set, and it is cleared here): that is what a
user waits for in a new session. Each function is timed on its first call and on the next one,
at the demo's size (the Cornell box, 640x480, 16 spp, 16 lights; ``jaxrtg demo``). Functions
that share programs (``render`` runs ``gbuffer``, ``gbuffer`` runs ``rasterize``) run in
processes of their own; the others run in pipeline order after their inputs were made.

``python -m benchmarks.aa_first_call`` prints the table; ``benchmarks/aa.py`` and
``benchmarks/raster.py`` include it in their results.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
W, H, SPP, LIGHTS = 640, 480, 16, 16

_PRELUDE = f"""
import json, sys, time
import jax, jax.numpy as jnp, numpy as np
import jaxrtg
from jaxrtg.scene import cornell_box, pack_lights
rows = []
def timed(name, what, fn, *a, **k):
    t0 = time.perf_counter(); out = jax.block_until_ready(fn(*a, **k)); first = time.perf_counter() - t0
    t0 = time.perf_counter(); jax.block_until_ready(fn(*a, **k)); nxt = time.perf_counter() - t0
    rows.append(dict(function=name, input=what, first=first, next=nxt))
    return out
scene = cornell_box(floor_texture="checker", specular_blocks=True, width={W}, height={H})
lights = jaxrtg.aa.light_grid(scene, {LIGHTS}, spread=0.6)
size = "{W}x{H}, {SPP} spp"
"""

GROUPS = {
    "gbuffer": """
timed("raster.gbuffer", size, jaxrtg.raster.gbuffer, scene, spp=16)
""",
    "render adaptive": """
timed("aa.render(method='adaptive')", size + ", 16 lights", lambda: jaxrtg.aa.render(scene, lights=lights, spp=16)[0])
""",
    "render ssaa": """
timed("aa.render(method='ssaa')", size + ", 16 lights",
      lambda: jaxrtg.aa.render(scene, lights=lights, spp=16, method="ssaa")[0])
""",
    "raster": """
from jaxrtg import raster
g = timed("raster.rasterize", size, raster.rasterize, scene.vertices, scene.faces, scene.camera, spp=16,
          pattern="rotated")
timed("raster.interpolate", size + ", uv", raster.interpolate, g, scene.faces, scene.uv)
timed("raster.attribute_derivatives", size + ", uv", raster.attribute_derivatives, g, scene.vertices, scene.faces,
      scene.camera, scene.uv)
rng = np.random.default_rng(0)
n = 1 << 18
timed("raster.splat_points", "2^18 points, 64 maps of 32x32", raster.splat_points, rng.uniform(0, 32, (n, 2)),
      rng.uniform(1, 2, n), rng.integers(0, 64, n), 64, 32)
""",
    "aa stages": """
from jaxrtg import aa
from jaxrtg.aa.deferred import light_arrays
g = jaxrtg.raster.gbuffer(scene, spp=16)
tables = timed("aa.scene_tables", "Cornell box", aa.scene_tables, scene)
packed = pack_lights(lights)
plan = timed("aa.classify", size, aa.classify, g, materials=scene, textures=tables, lights=packed, validate=False)
lst, _ = timed("aa.schedule", size, aa.schedule, plan)
la, eye = light_arrays(packed), jnp.asarray(scene.camera.eye, jnp.float32)
colors = timed("aa.shade_list", f"{int(lst.count)} clusters, 16 lights", aa.shade_list, g, plan, lst, tables, la, eye,
               model="blinn_phong")
timed("aa.resolve", size, aa.resolve, plan, lst, colors)
every = timed("aa.shade_every_sample", size + ", 16 lights", aa.shade_every_sample, g, tables, la, eye,
              model="blinn_phong")
img = timed("aa.resolve_samples", size, aa.resolve_samples, every, g.tri_id)
timed("aa.fxaa", size.split(",")[0], aa.fxaa, img)
""",
}


def measure(groups=None) -> list[dict]:
    """Rows {function, input, first s, next s}, one fresh process per group."""
    rows = []
    env = {k: v for k, v in os.environ.items() if k != "JAXRTG_COMPILATION_CACHE"}
    for name in groups or GROUPS:
        code = _PRELUDE + GROUPS[name] + "\nprint('ROWS' + json.dumps(rows))\n"
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True)
        line = [s for s in out.stdout.splitlines() if s.startswith("ROWS")]
        if out.returncode or not line:
            raise RuntimeError(f"first-call group {name!r} failed:\n{out.stderr[-3000:]}")
        rows += [dict(function=r["function"], input=r["input"], **{"first s": r["first"], "next s": r["next"]})
                 for r in json.loads(line[0][4:])]
    return rows


if __name__ == "__main__":
    for r in measure(sys.argv[1:] or None):
        print(f"{r['function']:34s} {r['input']:40s} first {r['first s']:7.2f} s   next {r['next s']:7.3f} s")
