"""Rasterizer throughput: jaxrtg.raster vs the NumPy reference, 1280x720 at 1, 4 and 16 spp.

Scenes: an icosphere (trimesh, subdivisions=6: 81,920 small triangles, half of them back
faces) and the built-in Cornell box (32 large triangles: the case that would blow up a
fixed per-triangle fragment budget). For each spp: host plan (validation + the jitted
box-area count + host sum), compile (``lower().compile()`` alone), steady state (median of the
compiled call), with and without back-face culling. The NumPy reference loops over
triangles in Python; on the icosphere it is run on every 8th triangle and its time scaled
by 8 (its cost is linear in the triangle count), on the Cornell box on the full scene.

Run: ``.venv/bin/python benchmarks/raster.py`` (about 3 minutes on 2 cores).
"""

from __future__ import annotations

import functools
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

import reference.raster as ref  # noqa: E402
from benchmarks.harness import Report, progress, time_call, time_jit  # noqa: E402
from jaxrtg.raster import gbuffer, pad_mesh, plan_raster, sample_offsets  # noqa: E402
from jaxrtg.raster.kernel import _raster_one  # noqa: E402
from jaxrtg.scene import Camera, cornell_box  # noqa: E402

W, H = 1280, 720
SPPS = (1, 4, 16)
REF_SUBSET = 8


def scenes():
    ico = trimesh.creation.icosphere(subdivisions=6)
    cam = Camera.look_at([0.0, 0.3, 2.6], [0, 0, 0], [0, 1, 0], 50.0, W, H)
    box = cornell_box(width=W, height=H)
    return [("icosphere", np.asarray(ico.vertices), np.asarray(ico.faces, np.int32), cam, REF_SUBSET),
            ("cornell_box", box.vertices, box.faces, box.camera, 1)]


def run_jaxrtg(vertices, faces, cam, spp, pattern, cull):
    t0 = time.perf_counter()
    plan = plan_raster(vertices, faces, cam, spp=spp, pattern=pattern, cull_backfaces=cull)
    vp, fp = pad_mesh(vertices, faces, plan.num_vertices, plan.num_faces)
    args = (jnp.asarray(vp, jnp.float32), jnp.asarray(fp), cam,
            jnp.asarray(sample_offsets(spp, pattern=pattern), jnp.float32), jnp.asarray(cull))
    kernel = jax.jit(functools.partial(_raster_one, plan))  # the plan is static
    host_s = time.perf_counter() - t0
    # steady-state host plan: the first call above also compiled the box-area count
    host = time_call(plan_raster, vertices, faces, cam, spp=spp, pattern=pattern, cull_backfaces=cull, repeat=3)
    compile_s, steady = time_jit(kernel, *args, repeat=5)
    g, overflow = kernel(*args)
    assert not bool(overflow)
    return plan, host_s, host.median, compile_s, steady.median, np.asarray(g.tri_id)


def main():
    report = Report("raster", "Rasterizer: jaxrtg.raster vs reference.raster at 1280x720",
                    ["scene", "triangles", "spp", "pairs", "blocks", "host_ms", "compile_s", "steady_ms", "Msamples_s",
                     "culled_ms", "Msamples_s_culled", "reference_s", "speedup"])
    rows = []
    for name, v, f, cam, subset in scenes():
        for spp in progress(SPPS, desc=name):
            pattern = "grid" if spp == 1 else "rotated"
            plan, first_host, host, compile_s, steady, ids = run_jaxrtg(v, f, cam, spp, pattern, False)
            _, _, _, _, steady_cull, _ = run_jaxrtg(v, f, cam, spp, pattern, True)
            t0 = time.perf_counter()
            r = ref.rasterize(v, f[::subset], cam, spp=spp, pattern=pattern)
            ref_s = (time.perf_counter() - t0) * subset
            if subset == 1:  # same scene: the two implementations must agree, rounding ties aside
                # (float32 and float64 depths may tie differently on a few samples)
                agree = (r.tri_id == ids).mean()
                assert agree > 0.995, f"{name} {spp} spp: only {agree:.4%} of samples agree with the reference"
                report.note(f"{name} {spp} spp: {agree:.3%} of sample ids equal the reference's.")
            samples = W * H * spp
            rows.append(report.add(
                scene=name, triangles=len(f), spp=spp, pairs=plan.pairs, blocks=plan.blocks, host_ms=host * 1e3, compile_s=compile_s,
                steady_ms=steady * 1e3, Msamples_s=samples / steady / 1e6, culled_ms=steady_cull * 1e3,
                Msamples_s_culled=samples / steady_cull / 1e6, reference_s=ref_s, speedup=ref_s / steady))
    report.note("steady_ms: median of 5 calls of the compiled kernel (host plan excluded); host_ms: median "
                "plan_raster (validation, jitted box-area count, host sum) after its first compile; "
                "compile_s: lower().compile() of the kernel alone.")
    report.note(f"reference_s: NumPy reference, one Python iteration per triangle; on the icosphere run on every "
                f"{REF_SUBSET}th triangle and scaled by {REF_SUBSET} (cost linear in triangles); full scene for "
                "the Cornell box (agreement of ids below; the rest are samples where float32 and float64 depths "
                "tie differently).")
    report.note("pairs / blocks: capacities of the (small triangle, pixel) and (large triangle, 8x8 block) lists "
                "(box areas / block counts, rounded up); spp samples are tested per pixel.")
    box = cornell_box(width=W, height=H, floor_texture="checker")
    t = time_call(gbuffer, box, spp=16, repeat=3)
    report.note(f"gbuffer(cornell_box, 1280x720, spp=16, rotated) incl. rasterize, interpolation of position/uv and "
                f"exact uv derivatives: {t.median * 1e3:.0f} ms median (steady state).")
    load = os.getloadavg()
    report.note(f"Shared machine: load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min) at the "
                "end of the run on 2 cores; absolute times vary up to 2x between runs, ratios less.")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name in dict.fromkeys(r["scene"] for r in rows):
        sel = [r for r in rows if r["scene"] == name]
        ax.plot([r["spp"] for r in sel], [r["Msamples_s"] for r in sel], "o-", label=f"jaxrtg {name}")
        ax.plot([r["spp"] for r in sel], [r["Msamples_s_culled"] for r in sel], "o--", label=f"jaxrtg {name}, culled")
        ax.plot([r["spp"] for r in sel], [W * H * r["spp"] / r["reference_s"] / 1e6 for r in sel], "x:",
                label=f"reference {name}")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("samples per pixel")
    ax.set_ylabel("M samples / s")
    ax.set_title("1280x720 rasterization")
    ax.legend(fontsize=7)
    report.write(plots=[("throughput", fig)])


if __name__ == "__main__":
    main()
