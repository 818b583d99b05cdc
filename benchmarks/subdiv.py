"""Subdivision: jaxrtg's basis function tables vs OpenSubdiv, scipy CSR and libigl, one run.

Cases: Loop on BigGuy (``loop/bigguy_tri.obj``) at L = 3, 4, 5 and Catmull-Clark on the BigGuy
quad mesh (``quad/bigguy.obj``) at L = 2, 3, 4, float32, one frame and a batch of 16 frames.
Reported separately: host precompute (plan), XLA compile, steady state (median ms per frame).

Rows:
- ``jaxrtg positions`` / ``jaxrtg positions+normals``: ``evaluate(plan, V, out=previous)`` (the
  frame loop of docs/subdivision.md: each frame written into the previous frame's donated
  memory), a ``normals="none"`` plan and a shading-normals plan;
- ``jaxrtg positions+normals, fresh output``: ``evaluate(plan, V)`` without ``out=`` (fresh
  output memory every call);
- ``OpenSubdiv CpuEvaluator``: ``Osd::CpuEvaluator::EvalStencils`` single-threaded over
  ``Far::StencilTable`` (float32, positions), timed by ``../shared/tools/osd_refine --stencils``
  (median of 50 after 3 warm-ups); its host time is ``TopologyRefiner`` refinement + stencil
  table build. Skipped with a note when the program is not built (``OSD_REFINE`` or
  ``$TMPDIR/osd_refine``; see ``../shared/tools/osd_refine/build.sh``);
- ``scipy S@V``: the plan as one CSR matrix (``plan.to_scipy()``, float32), one product;
- ``igl.loop`` (Loop, L <= 4): libigl's recursive Loop per frame (Warren's beta).

Also: first-call latency (compile included) of each public subdiv function at the demo's sizes,
each in a fresh process; adaptive tessellation frames/s at a camera-driven level pattern vs the
uniform mesh at the same maximum level.

Run: ``flock /work/locks/heavy .venv/bin/python -m benchmarks.subdiv`` (all parts, results
written). Parts (printed, results not written): ``--quick`` (the smallest level of each case),
``--cases loop,catmark`` and ``--levels 3,4`` (a subset of the cases), ``--no-first-calls``,
``--no-adaptive``; ``--help`` lists them.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import SHARED_DATA, Report, block, time_call  # noqa: E402

CASES = [("loop/bigguy_tri.obj", "loop", (3, 4, 5)), ("quad/bigguy.obj", "catmark", (2, 3, 4))]
BATCH = 16
STEADY = dict(warmup=3, repeat=9, min_time=0.3)
#: Targets of issue #14: at least these ratios, jaxrtg positions(+normals) per frame vs peer.
TARGETS = {"OpenSubdiv CpuEvaluator": 4.0, "scipy S@V": 5.0}


def osd_program() -> Path | None:
    path = Path(os.environ.get("OSD_REFINE", Path(os.environ.get("TMPDIR", "/tmp")) / "osd_refine"))
    return path if path.exists() else None


def osd_stencils(program: Path, mesh: Path, scheme: str, level: int) -> dict:
    """OpenSubdiv's stencil build and single-thread CPU evaluation (osd_refine --stencils)."""
    out = subprocess.run([str(program), str(mesh), "--scheme", scheme, "--level", str(level),
                          "--stencils", "--quiet"], capture_output=True, text=True, check=True)
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("stencils:"))
    return {k: float(v) for k, v in (kv.split("=") for kv in line.split()[1:])
            if k in ("refine_ms", "build_ms", "eval_ms_median", "out_vertices")}


def time_donated(plan, V, **timing):
    """(compile s, steady Timing) of the frame loop ``out = evaluate(plan, V, out=out)``."""
    import jax

    import jaxrtg
    from jaxrtg.subdiv.evaluate import program

    fn = program(jax.default_backend())
    shape = V.shape[:-2] + (plan.num_vertices, 3)
    zeros = jaxrtg.subdiv.Subdivided(jax.numpy.zeros(shape, V.dtype),
                                     None if plan.normals == "none" else jax.numpy.zeros(shape, V.dtype))
    t0 = time.perf_counter()
    fn.lower(plan, V, zeros).compile()
    compile_s = time.perf_counter() - t0
    state = [block(jaxrtg.subdiv.evaluate(plan, V))]

    def step():
        state[0] = jaxrtg.subdiv.evaluate(plan, V, out=state[0])
        return state[0]
    return compile_s, time_call(step, **timing)


def plan_time(mesh, **kw):
    """Seconds of a plan from scratch (plan and table caches cleared), and the plan."""
    import importlib

    import jaxrtg

    importlib.import_module("jaxrtg.subdiv.plan")._PLANS.clear()
    importlib.import_module("jaxrtg.subdiv.tables")._MEMORY.clear()
    t0 = time.perf_counter()
    p = jaxrtg.subdiv.plan(mesh, **kw)
    return time.perf_counter() - t0, p


FIRST_CALL = {
    "plan": "p = S.plan(m.faces, level=3)",
    "evaluate": "jax.block_until_ready(S.evaluate(S.plan(m.faces, level=3), m.vertices))",
    "evaluate (catmark)": "jax.block_until_ready(S.evaluate(S.plan(c, level=3, scheme='catmark'), c.vertices))",
    "adaptive": "p = S.plan(m.faces, level=3); jax.block_until_ready(S.adaptive(p, m.vertices, "
                "levels=np.arange(len(p.coarse_edges)) % 3 + 1).positions)",
    "substitute": "jax.block_until_ready(S.substitute(m.vertices, m.faces, method='qas', level=3))",
}


def first_calls() -> dict:
    """Seconds of each public function's first call (compile included), fresh process each,
    at the demo's sizes (the built-in irregular mesh at level 3, the cube for catmark)."""
    out = {}
    for name, stmt in FIRST_CALL.items():
        code = ("import time, numpy as np, jax, jaxrtg; S = jaxrtg.subdiv; m = jaxrtg.mesh.irregular(); "
                "c = jaxrtg.mesh.cube(quads=True); jax.block_until_ready(jax.numpy.zeros(1)); "
                f"t0 = time.perf_counter(); {stmt}; print(time.perf_counter() - t0)")
        env = dict(os.environ, JAXRTG_COMPILATION_CACHE="")
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env=env)
        out[name] = float(r.stdout.strip().splitlines()[-1])
    return out


def adaptive_case(rep: Report) -> None:
    """Adaptive vs uniform on the BigGuy quad mesh, Catmull-Clark L = 4, a close-up camera."""
    import jax

    import jaxrtg
    from jaxrtg.scene import Camera

    m = jaxrtg.mesh.load(SHARED_DATA / "meshes" / "quad" / "bigguy.obj")
    V = np.asarray(m.vertices, np.float32)
    L = 4
    p = jaxrtg.subdiv.plan(m, level=L, scheme="catmark")
    c = V.mean(0)
    r = float(np.ptp(V, axis=0).max())
    cam = Camera.look_at(c + np.array([0.35 * r, -0.55 * r, 0.25 * r]), c + np.array([0.1 * r, 0, 0.2 * r]),
                         [0, 0, 1], 45.0, 1280, 720)
    uniform_ms = time_donated(p, jax.numpy.asarray(V), **STEADY)[1].ms()
    for px in (2.0, 4.0, 8.0):
        t = jaxrtg.subdiv.adaptive(p, V, camera=cam, edge_pixels=px)
        timing = time_call(lambda: jaxrtg.subdiv.adaptive(p, V, camera=cam, edge_pixels=px).positions,
                           warmup=1, repeat=5, min_time=0.3)
        top = int(t.levels.max())
        ref = jaxrtg.subdiv.plan(m, level=top, scheme="catmark")
        tri_uniform = 2 * len(ref.faces)
        xy, depth = cam.project(np.asarray(t.positions))
        xy = np.asarray(xy)
        e = jaxrtg.mesh.edges(t.faces).vertices
        seen = (np.asarray(depth)[e] > 0).all(1)
        worst_a = float(np.linalg.norm(xy[e[:, 0]] - xy[e[:, 1]], axis=1)[seen].max())
        Pu = np.asarray(jaxrtg.subdiv.evaluate(ref, V).positions)
        xyu, du = cam.project(Pu)
        xyu = np.asarray(xyu)
        eu = jaxrtg.mesh.edges(ref.triangles).vertices
        seenu = (np.asarray(du)[eu] > 0).all(1)
        worst_u = float(np.linalg.norm(xyu[eu[:, 0]] - xyu[eu[:, 1]], axis=1)[seenu].max())
        rep.add(case=f"edge_pixels={px:g}", levels=f"{int(t.levels.min())}-{top}",
                adaptive_triangles=len(t.faces), uniform_triangles=tri_uniform,
                saved=1 - len(t.faces) / tri_uniform, adaptive_max_edge_px=worst_a,
                uniform_max_edge_px=worst_u, adaptive_ms=timing.ms(),
                uniform_L4_ms=uniform_ms, fps_adaptive=1e3 / timing.ms(), fps_uniform=1e3 / uniform_ms)


def main(argv=None) -> None:
    import igl
    import jax.numpy as jnp

    import jaxrtg

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the smallest level of each case only")
    ap.add_argument("--cases", default="loop,catmark", help="schemes to run (default: both)")
    ap.add_argument("--levels", default=None, help="levels to run, e.g. 3,4 (default: all)")
    ap.add_argument("--no-first-calls", action="store_true", help="skip the first-call latencies")
    ap.add_argument("--no-adaptive", action="store_true", help="skip the adaptive case")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    schemes = set(args.cases.split(","))
    only = None if args.levels is None else {int(x) for x in args.levels.split(",")}
    partial = args.quick or schemes != {"loop", "catmark"} or only is not None \
        or args.no_first_calls or args.no_adaptive
    quick = args.quick
    osd = osd_program()
    rep = Report("subdiv", "Subdivision: basis function tables vs OpenSubdiv and peers (float32)", [
        "mesh", "scheme", "L", "frames", "out_verts", "method", "ms_per_frame", "Mverts_per_s",
        "x_vs_osd", "x_vs_scipy", "host_s", "compile_s"])
    summary = []
    for rel, scheme, levels in CASES:
        path = SHARED_DATA / "meshes" / rel
        m = jaxrtg.mesh.load(path)
        V = np.asarray(m.vertices, np.float32)
        name = path.stem
        if scheme not in schemes:
            continue
        for L in levels[:1] if quick else [lv for lv in levels if only is None or lv in only]:
            kw = dict(level=L, scheme=scheme, **({"beta": "loop"} if scheme == "loop" else {}))
            host_s, p = plan_time(m, **kw)
            _, pn = plan_time(m, normals="none", **kw)
            N = p.num_vertices
            rows = {}

            def add(method, frames, ms, host=float("nan"), comp=float("nan")):
                rows[(method, frames)] = ms
                rep.add(mesh=name, scheme=scheme, L=L, frames=frames, out_verts=N, method=method,
                        ms_per_frame=ms, Mverts_per_s=N / ms / 1e3, x_vs_osd=float("nan"),
                        x_vs_scipy=float("nan"), host_s=host, compile_s=comp)

            for frames in (1, BATCH):
                if frames > 1 and L == levels[-1]:
                    continue
                rng = np.random.default_rng(0)
                Vf = V if frames == 1 else V[None] + rng.normal(scale=1e-3, size=(frames,) + V.shape).astype(np.float32)
                Vj = jnp.asarray(Vf)
                c1, t1 = time_donated(pn, Vj, **STEADY)
                add("jaxrtg positions", frames, t1.ms() / frames, host_s, c1)
                c2, t2 = time_donated(p, Vj, **STEADY)
                add("jaxrtg positions+normals", frames, t2.ms() / frames, host_s, c2)
                t3 = time_call(lambda: jaxrtg.subdiv.evaluate(p, Vj), **STEADY)
                add("jaxrtg positions+normals, fresh output", frames, t3.ms() / frames, host_s, c2)
                t0 = time.perf_counter()
                S = p.to_scipy().astype(np.float32)
                s_host = time.perf_counter() - t0
                if frames == 1:
                    add("scipy S@V", 1, time_call(lambda: S @ V, **STEADY).ms(), s_host)
                else:
                    add("scipy S@V", frames, time_call(lambda: [S @ x for x in Vf], warmup=1, repeat=3,
                                                       min_time=0.3).ms() / frames, s_host)
            if osd is not None:
                o = osd_stencils(osd, path, scheme, L)
                if int(o["out_vertices"]) < N:
                    rep.note(f"{name} L={L}: OpenSubdiv evaluates {int(o['out_vertices'])} vertices, "
                             f"jaxrtg {N}")
                add("OpenSubdiv CpuEvaluator", 1, o["eval_ms_median"],
                    (o["refine_ms"] + o["build_ms"]) / 1e3)
            if scheme == "loop" and L <= 4:
                F64, V64 = np.asarray(m.faces, np.int64), V.astype(np.float64)
                add("igl.loop", 1, time_call(lambda: igl.loop(V64, F64, L), repeat=3, warmup=0).ms())
            for r in rep.rows:
                if r["mesh"] == name and r["L"] == L:
                    osd_ms = rows.get(("OpenSubdiv CpuEvaluator", 1))
                    sc = rows.get(("scipy S@V", r["frames"]))
                    r["x_vs_osd"] = osd_ms / r["ms_per_frame"] if osd_ms and r["frames"] == 1 else float("nan")
                    r["x_vs_scipy"] = sc / r["ms_per_frame"] if sc else float("nan")
            ours = rows[("jaxrtg positions", 1)]
            both = rows[("jaxrtg positions+normals", 1)]
            osd_ms = rows.get(("OpenSubdiv CpuEvaluator", 1))
            sc = rows[("scipy S@V", 1)]
            osd_host = next((r["host_s"] for r in rep.rows if r["mesh"] == name and r["L"] == L
                             and r["method"] == "OpenSubdiv CpuEvaluator"), float("nan"))
            summary.append(f"| {name} | {scheme} | {L} | {N:,} | {ours:.2f} | {both:.2f} | "
                           + (f"{osd_ms:.2f} | {osd_ms / ours:.1f}x / {osd_ms / both:.1f}x | " if osd_ms else "n/a | n/a | ")
                           + f"{sc:.2f} | {sc / ours:.1f}x / {sc / both:.1f}x | {host_s:.3f} | "
                           + (f"{osd_host:.3f} ({host_s / osd_host:.1f}x) |" if osd_ms else "n/a |"))
            print(summary[-1], flush=True)
    if osd is None:
        rep.note("OpenSubdiv rows skipped: osd_refine is not built (apt-get install -y libosd-dev g++; "
                 "bash ../shared/tools/osd_refine/build.sh).")
    rep.note("jaxrtg rows: median ms per frame of the donated frame loop (out=previous); "
             "'fresh output': evaluate without out=. Peers compute positions only.")
    rep.note("x_vs_osd, x_vs_scipy: peer ms / this row's ms, same run (OpenSubdiv: one frame).")
    rep.note(f"Medians of >= {STEADY['repeat']} calls and >= {STEADY['min_time']} s after "
             f"{STEADY['warmup']} warm-ups; igl.loop: median of 3, no warm-up.")
    sections = ["## Summary", "",
                "ms per frame, one frame, float32; ratios: peer ms / jaxrtg ms for positions / for "
                "positions+normals (targets: >= 4x OpenSubdiv, >= 5x scipy); host: plan seconds vs "
                "OpenSubdiv's refinement + stencil table build.", "",
                "| mesh | scheme | L | vertices | jaxrtg positions | jaxrtg +normals | OpenSubdiv | "
                "x OpenSubdiv | scipy S@V | x scipy | plan (s) | OpenSubdiv host (s) |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|"] + summary
    if not quick and not args.no_first_calls:
        fc = first_calls()
        sections += ["", "## First call", "",
                     "Seconds of each public function's first call in a fresh process (trace, "
                     "compile and run; no persistent compilation cache), at the demo's sizes: the "
                     "built-in irregular mesh at level 3 (the cube for catmark).", "",
                     "| function | first call (s) |", "|---|---|"]
        sections += [f"| `{k}` | {v:.2f} |" for k, v in fc.items()]
    if not quick and not args.no_adaptive:
        arep = Report("subdiv_adaptive", "", ["case", "levels", "adaptive_triangles",
                                               "uniform_triangles", "saved", "adaptive_max_edge_px",
                                               "uniform_max_edge_px", "adaptive_ms", "uniform_L4_ms",
                                               "fps_adaptive", "fps_uniform"])
        adaptive_case(arep)
        sections += ["", "## Adaptive", "",
                     "Catmull-Clark BigGuy (quad) with a plan of level 4, a 1280x720 close-up "
                     "camera, `adaptive(plan, V, camera=cam, edge_pixels=px)`: triangles against "
                     "the uniform mesh at the adaptive pattern's maximum level (the uniform mesh "
                     "with the same maximum projected edge length, columns max_edge_px); ms per "
                     "frame of the whole call (criteria, host tessellation, evaluation of the used "
                     "vertices) against the uniform donated evaluate at level 4.", ""]
        sections += arep.markdown().splitlines()[2:-2]
    if partial:
        print(rep.markdown() + "\n" + "\n".join(sections))
    else:
        md = rep.write()
        md.write_text(md.read_text() + "\n" + "\n".join(sections) + "\n")


if __name__ == "__main__":
    main()
