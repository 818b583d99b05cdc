"""Rasterizer throughput: jaxrtg.raster vs the NumPy reference, 1280x720 at 1, 4 and 16 spp.

Scenes: an icosphere (trimesh, subdivisions=6: 81,920 small triangles, half of them back
faces) and the built-in Cornell box (32 large triangles: the case that would blow up a
fixed per-triangle fragment budget). For each spp: host plan (validation + the jitted
box-area count + host sum), compile (``lower().compile()`` alone), steady state (median of the
compiled call), with and without back-face culling, and with the previous result donated
(``rasterize(out=previous)``: no fresh output memory). The NumPy reference loops over
triangles in Python; on the icosphere it is run on every 8th triangle and its time scaled
by 8 (its cost is linear in the triangle count), on the Cornell box on the full scene.

Run: ``.venv/bin/python benchmarks/raster.py`` (about 3 minutes on 2 cores).
"""

from __future__ import annotations

import argparse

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
from benchmarks.harness import RESULTS, Report, progress, time_call, time_jit  # noqa: E402
from jaxrtg.raster import gbuffer, pad_mesh, plan_raster, sample_offsets  # noqa: E402
from jaxrtg.raster import kernel as K  # noqa: E402
from jaxrtg.raster.kernel import _raster_one  # noqa: E402
from jaxrtg.raster.plan import classify as setup  # noqa: E402
from jaxrtg.scene import Camera, cornell_box  # noqa: E402

W, H = 1280, 720
SPPS = (1, 4, 16)
REF_SUBSET = 8


@jax.jit
def write_only(tri, z):
    """The output's memory roofline: (tri_id, depth, bary)-shaped arrays written from (H, W, S)
    inputs and nothing else computed (fresh buffers each call)."""
    return tri + 1, z * 2.0, jnp.broadcast_to(z[..., None], z.shape + (3,)) * 3.0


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
    ids = np.asarray(g.tri_id)
    # rasterize(out=previous): the same kernel writing into the previous result's donated memory.
    state = [g]

    def donated():
        state[0], overflow = K._raster_jit(plan, *args, batched=False, out=state[0])
        return state[0], overflow

    steady_donated = time_call(donated, repeat=5)
    assert np.array_equal(np.asarray(state[0].tri_id), ids)
    return plan, host_s, host.median, compile_s, steady.median, steady_donated.median, ids


def stages(vertices, faces, cam, spp, pattern):
    """Steady ms of each stage of the kernel, each jitted alone on the previous stage's output:
    setup (per-triangle edge functions, boxes, sizes), the key pass (depth and id in one scatter-min
    of 64-bit keys), barycentrics; the key pass's (small triangle, pixel) part split into its
    coverage math alone and its scatter-min alone; the two-pass form it replaced (depth pass, then
    the id pass that recomputes coverage; float64 still takes it); and the memory roofline of the
    output: an XLA program that only writes tri_id + depth + bary (20 bytes per sample) into fresh
    buffers (as every call of the kernel does), the same into donated buffers it reuses, and a
    NumPy copy of the same bytes."""
    from benchmarks.harness import memory_bandwidth_copy

    plan = plan_raster(vertices, faces, cam, spp=spp, pattern=pattern)
    vp, fp = pad_mesh(vertices, faces, plan.num_vertices, plan.num_faces)
    v, f = jnp.asarray(vp, jnp.float32), jnp.asarray(fp)
    off = jnp.asarray(sample_offsets(spp, pattern=pattern), jnp.float32)
    cull = jnp.asarray(False)
    run_setup = jax.jit(lambda v, f, c: setup(v, f, c, cull))
    cls = run_setup(v, f, cam)
    run_keys = jax.jit(lambda cls, c: K.key_pass(plan, cls, c, off)[:2])
    zbuf, ibuf = run_keys(cls, cam)
    run_depth = jax.jit(lambda cls, c: K.depth_pass(plan, cls, c, off)[0])
    run_ids = jax.jit(lambda cls, c, z: K.id_pass(plan, cls, c, off, z))
    tri = jnp.where(ibuf == K._NO_TRI, -1, ibuf)
    run_bary = jax.jit(lambda coef, t: K.barycentrics(coef, t, off))
    out = {"setup": time_call(run_setup, v, f, cam, repeat=5).median,
           "key pass": time_call(run_keys, cls, cam, repeat=5).median,
           "barycentrics": time_call(run_bary, cls["coef"], tri, repeat=5).median}
    # The key pass split in two: its (small triangle, pixel) fragments computed and reduced without
    # any scatter (coverage math alone), and the scatter-min alone of the same fragments' keys (same
    # indices, same rows of S keys) into an empty key buffer: what the pass would cost with free math.
    n_chunks = plan.pairs // plan.chunk

    def pixels_of(cls, c, i):
        px, _, _ = K._fragments(plan, cls, c, off)
        return px(i)

    def all_fragments(cls, c):
        flat, d, t = jax.lax.map(lambda i: pixels_of(cls, c, i), jnp.arange(n_chunks))
        return flat.reshape(-1), d.reshape(-1, spp), t.reshape(-1)

    coverage_only = jax.jit(lambda cls, c: jax.lax.fori_loop(
        0, n_chunks, lambda i, acc: acc + jnp.sum(jnp.where(jnp.isfinite(pixels_of(cls, c, i)[1]), 1.0, 0.0)),
        jnp.zeros((), jnp.float32)))

    @jax.jit
    def scatter_only(flat, d, t):
        with jax.enable_x64(True):
            keys = jnp.full(K._buffer_shape(plan), K._NO_KEY, jnp.uint64)
            return K._pixel_min(keys, flat, K._keys(d, t[:, None]))

    frags = jax.jit(all_fragments)(cls, cam)
    out["key pass: coverage math alone"] = time_call(coverage_only, cls, cam, repeat=5).median
    out["key pass: scatter-min alone"] = time_call(scatter_only, *frags, repeat=5).median
    del frags
    out["two-pass form: depth pass"] = time_call(run_depth, cls, cam, repeat=5).median
    out["two-pass form: id pass"] = time_call(run_ids, cls, cam, zbuf, repeat=5).median
    out["write only (roofline)"] = time_call(write_only, tri, zbuf, repeat=5).median
    # The same writes into donated buffers of the output's shapes: XLA reuses them, so no fresh
    # (never touched) pages are faulted in. The gap to the line above is what fresh outputs cost.
    donated = jax.jit(lambda t, z, b: (t + 1, z * 2.0, b * 3.0), donate_argnums=(0, 1, 2))
    state = (tri + 0, zbuf * 1.0, jnp.broadcast_to(zbuf[..., None], zbuf.shape + (3,)) * 1.0)
    state = jax.block_until_ready(donated(*state))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        state = jax.block_until_ready(donated(*state))
        times.append(time.perf_counter() - t0)
    out["write only, donated buffers"] = sorted(times)[2]
    del state
    nbytes = W * H * spp * 20
    out["numpy copy of the output bytes"] = nbytes / memory_bandwidth_copy(nbytes)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-first-calls", action="store_true",
                    help="skip the fresh-process first-call table of raster_summary.md")
    args = ap.parse_args(argv)
    report = Report("raster", "Rasterizer: jaxrtg.raster vs reference.raster at 1280x720",
                    ["scene", "triangles", "spp", "pairs", "blocks", "host_ms", "compile_s", "steady_ms", "Msamples_s",
                     "culled_ms", "Msamples_s_culled", "donated_ms", "Msamples_s_donated", "culled_donated_ms", "Msamples_s_culled_donated", "reference_s",
                     "speedup"])
    rows, stage_rows = [], []
    for name, v, f, cam, subset in scenes():
        for spp in progress(SPPS, desc=name):
            pattern = "grid" if spp == 1 else "rotated"
            plan, first_host, host, compile_s, steady, steady_out, ids = run_jaxrtg(v, f, cam, spp, pattern, False)
            steady_cull, steady_cull_out = run_jaxrtg(v, f, cam, spp, pattern, True)[4:6]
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
                Msamples_s_culled=samples / steady_cull / 1e6, donated_ms=steady_out * 1e3,
                Msamples_s_donated=samples / steady_out / 1e6, culled_donated_ms=steady_cull_out * 1e3,
                Msamples_s_culled_donated=samples / steady_cull_out / 1e6, reference_s=ref_s, speedup=ref_s / steady))
    report.note("donated_ms: the same kernel called as rasterize(out=previous) does, writing into the previous "
                "result's donated buffers (the same ids, checked).")
    report.note("steady_ms: median of 5 calls of the compiled kernel (host plan excluded); host_ms: median "
                "plan_raster (validation, jitted box-area count, host sum) after its first compile; "
                "compile_s: lower().compile() of the kernel alone.")
    report.note(f"reference_s: NumPy reference, one Python iteration per triangle; on the icosphere run on every "
                f"{REF_SUBSET}th triangle and scaled by {REF_SUBSET} (cost linear in triangles); full scene for "
                "the Cornell box (agreement of ids below; the rest are samples where float32 and float64 depths "
                "tie differently).")
    report.note("pairs / blocks: capacities of the (small triangle, pixel) and (large triangle, 8x8 block) lists "
                "(box areas / block counts, rounded up); spp samples are tested per pixel.")
    ico_v, ico_f, ico_cam = scenes()[0][1:4]
    for spp in progress(SPPS, desc="stages"):
        st = stages(ico_v, ico_f, ico_cam, spp, "grid" if spp == 1 else "rotated")
        report.note(f"icosphere {spp} spp stages (ms, each jitted alone): " + ", ".join(
            f"{k} {v * 1e3:.1f}" for k, v in st.items()) + f"; output {W * H * spp * 20 / 1e6:.0f} MB")
        stage_rows.append((spp, st))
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
        ax.plot([r["spp"] for r in sel], [r["Msamples_s_donated"] for r in sel], "s-.",
                label=f"jaxrtg {name}, out= donated")
        ax.plot([r["spp"] for r in sel], [W * H * r["spp"] / r["reference_s"] / 1e6 for r in sel], "x:",
                label=f"reference {name}")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("samples per pixel")
    ax.set_ylabel("M samples / s")
    ax.set_title("1280x720 rasterization")
    ax.legend(fontsize=7)
    report.write(plots=[("throughput", fig)])
    first = [] if args.no_first_calls else first_calls()
    (RESULTS / "raster_summary.md").write_text(summary_markdown(rows, stage_rows, first))


def first_calls():
    from benchmarks.aa_first_call import measure

    return measure(["raster", "gbuffer"])


def summary_markdown(rows, stage_rows, first) -> str:
    """The sections docs/raster.md copies (benchmarks/sync_docs.py)."""
    from benchmarks.harness import machine_info

    info = machine_info()
    out = ["# Rasterizer: the last benchmark run", "",
           f"`python -m benchmarks.raster`, {info['date']}, {info['cores']} cores, JAX {info['jax']} on "
           f"{', '.join(info['devices'])}; 1280x720. Full rows in `raster.md` / `raster.json`.", "",
           "## Throughput", "", "| scene | triangles | spp | steady ms | M samples/s | culled ms | out= donated ms | "
           "M samples/s donated | culled + donated ms | M samples/s culled + donated | NumPy reference s | speed-up |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['scene']} | {r['triangles']} | {r['spp']} | {r['steady_ms']:.1f} | {r['Msamples_s']:.1f} | "
                   f"{r['culled_ms']:.1f} | {r['donated_ms']:.1f} | {r['Msamples_s_donated']:.1f} | "
                   f"{r['culled_donated_ms']:.1f} | {r['Msamples_s_culled_donated']:.1f} | "
                   f"{r['reference_s']:.3g} | {r['speedup']:.0f}x |")
    names = list(stage_rows[0][1]) if stage_rows else []
    out += ["", "## Stages (icosphere, ms)", "",
            "Each stage jitted alone on the previous one's output; the last two columns are the memory roofline "
            "of the output (tri_id + depth + bary, 20 bytes per sample): an XLA program that only writes those "
            "arrays, and a NumPy copy of as many bytes.", "",
            "| spp | " + " | ".join(names) + " | sum of stages | M samples/s at the write-only roofline |",
            "|---|" + "---|" * (len(names) + 2)]
    for spp, st in stage_rows:
        total = sum(st[k] for k in ("setup", "key pass", "barycentrics"))
        out.append(f"| {spp} | " + " | ".join(f"{st[k] * 1e3:.1f}" for k in names) + f" | {total * 1e3:.1f} | "
                   f"{W * H * spp / st['write only (roofline)'] / 1e6:.0f} |")
    if first:
        out += ["", "## First calls", "", "Each group in a fresh process (`benchmarks/aa_first_call.py`).", "",
                "| function | input | first call s | next call s |", "|---|---|---|---|"]
        out += [f"| `{r['function']}` | {r['input']} | {r['first s']:.2f} | {r['next s']:.3f} |" for r in first]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
