"""The thesis's baselines (its Table 0.1, Figs. 0.4–0.5): linear, Phong, PN and QAS vs BFT.

For every mesh and level: each substitute's distance to the true Loop limit surface (BFT
``evaluate`` with ``limit=True`` at the same level: the same welded vertices, so the error is per
vertex), its one-sided geometric distance to the limit mesh (libigl point-to-mesh), its normal
deviation from the exact limit normals near extraordinary vertices and everywhere, and its speed
(compile, steady-state ms/frame, output triangles/s; one frame and a batch of 16, float32) beside
BFT ``evaluate`` in the same run.

Run: ``.venv/bin/python benchmarks/subdiv_substitutes.py`` (about 3–5 minutes on 2 cores).
Writes ``benchmarks/results/subdiv_substitutes.{md,json}`` and ``_errors.png``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks.harness import SHARED_DATA, Report, progress, time_jit  # noqa: E402

METHODS = ("linear", "phong", "pn", "qas")
LEVELS = (3, 4)
BATCH = 16


def load_meshes():
    import igl

    import jaxrtg

    meshes = {}
    for name in ("bigguy_tri.obj", "monsterfrog_tri.obj", "ico4.obj"):
        V, F = igl.read_triangle_mesh(str(SHARED_DATA / "meshes" / "loop" / name))[:2]
        meshes[name.split(".")[0]] = (np.asarray(V, np.float64), np.asarray(F, np.int32))
    m = jaxrtg.mesh.irregular()
    meshes["irregular (built-in)"] = (np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int32))
    return meshes


def angles_deg(a, b):
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c = np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def near_ev_mask(faces, source_face):
    """Output vertices whose source face has an extraordinary corner (the EVs' 1-ring patches)."""
    import jaxrtg

    ev = np.zeros(int(faces.max()) + 1, bool)
    ev[jaxrtg.mesh.extraordinary_vertices(faces)] = True
    return ev[faces].any(1)[np.asarray(source_face)]


def frames(V, count, seed=0):
    """``count`` animated copies of V (small smooth wobble), float32 (T, V, 3)."""
    rng = np.random.default_rng(seed)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    out = [V + 0.01 * diag * np.sin(V @ rng.normal(size=(3, 3)) / diag * 3 + t) for t in range(count)]
    return np.asarray(out, np.float32)


def bft_jit(plan):
    """jax.jit of ``evaluate(plan, v)``, timed like the substitutes."""
    import jaxrtg.subdiv as sd

    return jax.jit(lambda v: sd.evaluate(plan, v))


def error_rows(report, name, V, F, level, timing):
    import igl

    import jaxrtg.subdiv as sd

    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    V32 = jnp.asarray(V, jnp.float32)
    t0 = time.perf_counter()
    bft = sd.plan(F, level=level)
    bft_host = time.perf_counter() - t0
    truth_plan = sd.plan(F, level=level, limit=True, normals="limit")
    truth = sd.evaluate(truth_plan, V32)
    lim_p, lim_n = np.asarray(truth.positions, np.float64), np.asarray(truth.normals, np.float64)
    near = near_ev_mask(F, bft.source_face)
    faces_out = np.asarray(bft.faces)
    n_tri = faces_out.shape[0]
    VB = jnp.asarray(frames(V, BATCH))

    def measure(label, pos, nrm, host_s, fn):
        pos = np.asarray(pos, np.float64)
        d = np.linalg.norm(pos - lim_p, axis=1) / diag
        if label == "BFT limit":  # the truth itself: distance 0 by construction
            g = np.zeros(len(pos))
        else:
            g = np.sqrt(np.maximum(igl.point_mesh_squared_distance(pos, lim_p, faces_out)[0], 0)) / diag
        ang = angles_deg(nrm, lim_n)
        row = dict(mesh=name, L=level, method=label, tris=n_tri,
                   max_err=float(d.max()), rms_err=float(np.sqrt(np.mean(d**2))),
                   geo_max=float(g.max()), geo_rms=float(np.sqrt(np.mean(g**2))),
                   nrm_ev_max=float(ang[near].max()) if near.any() else 0.0,
                   nrm_ev_p99=float(np.percentile(ang[near], 99)) if near.any() else 0.0,
                   nrm_ev_mean=float(ang[near].mean()) if near.any() else 0.0,
                   nrm_mean=float(ang.mean()), host_ms=host_s * 1e3)
        if timing:
            c1, t1 = time_jit(fn, V32)
            cb, tb = time_jit(fn, VB, repeat=3)
            row.update(compile_s=c1, ms_frame=t1.ms(), mtris_s=n_tri / t1.median / 1e6,
                       batch_ms_frame=tb.ms() / BATCH, batch_mtris_s=n_tri * BATCH / tb.median / 1e6)
        else:
            row.update(compile_s=float("nan"), ms_frame=float("nan"), mtris_s=float("nan"),
                       batch_ms_frame=float("nan"), batch_mtris_s=float("nan"))
        report.add(**row)

    # BFT (plain L steps, shading normals) beside the substitutes: its distance to the limit is the
    # plain-subdivision error (shrinks ~4x per level), its cost the reference for the ratios.
    out = sd.evaluate(bft, V32)
    measure("BFT", out.positions, out.normals, bft_host, bft_jit(bft))
    measure("BFT limit", truth.positions, truth.normals, 0.0, bft_jit(truth_plan))
    for method in METHODS:
        t0 = time.perf_counter()
        sd.substitute_plan(F, method=method, level=level)
        host = time.perf_counter() - t0  # BFT plan of the same level is cached by then only for its layout
        res = sd.substitute(V32, F, method=method, level=level)
        fn = jax.jit(lambda v, m=method: sd.substitute(v, F, method=m, level=level))
        measure(method, res.positions, res.normals, host, fn)


def plot(report):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in report.rows if r["L"] == max(LEVELS)]
    meshes = list(dict.fromkeys(r["mesh"] for r in rows))
    labels = ["linear", "phong", "pn", "qas", "BFT"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    width = 0.8 / len(labels)
    for k, lab in enumerate(labels):
        e = [next(r["rms_err"] for r in rows if r["mesh"] == m and r["method"] == lab) for m in meshes]
        a = [next(r["nrm_ev_mean"] for r in rows if r["mesh"] == m and r["method"] == lab) for m in meshes]
        x = np.arange(len(meshes)) + k * width
        axes[0].bar(x, e, width, label=lab)
        axes[1].bar(x, a, width, label=lab)
    for ax, t in zip(axes, ("RMS distance to the limit / bbox diagonal", "mean normal deviation near EVs (deg)")):
        ax.set_xticks(np.arange(len(meshes)) + 0.4 - width / 2, meshes, fontsize=8)
        ax.set_yscale("log")
        ax.set_title(f"{t}, L={max(LEVELS)}", fontsize=9)
    axes[0].legend(fontsize=8)
    return fig


def reference_cross_check(report):
    """The 'truth' (BFT limit) against the NumPy reference's L steps + limit masks, one small case."""
    from scipy.spatial import cKDTree

    import jaxrtg
    import jaxrtg.subdiv as sd
    from reference import subdiv as ref

    m = jaxrtg.mesh.irregular()
    with jax.enable_x64(True):
        truth = sd.evaluate(sd.plan(m.faces, level=2, limit=True), jnp.asarray(m.vertices, jnp.float64))
    rp = ref.plan(np.asarray(m.faces), level=2, limit=True)
    rv = np.asarray(ref.evaluate(rp, np.asarray(m.vertices)).positions, np.float64)
    pos = np.asarray(truth.positions)
    dist, _ = cKDTree(rv).query(pos)
    diag = np.linalg.norm(m.vertices.max(0) - m.vertices.min(0))
    report.note(f"Cross-check of the truth: BFT `limit=True` vs `reference.subdiv.plan(..., limit=True)` / `evaluate` on "
                f"the built-in irregular mesh at L=2 (float64, vertices matched by nearest neighbour): "
                f"{len(pos)} vs {len(rv)} vertices, max distance {dist.max() / diag:.2e} of the bbox diagonal.")


def main():
    cols = ["mesh", "L", "method", "tris", "max_err", "rms_err", "geo_max", "geo_rms", "nrm_ev_max",
            "nrm_ev_p99", "nrm_ev_mean", "nrm_mean", "host_ms", "compile_s", "ms_frame", "mtris_s", "batch_ms_frame",
            "batch_mtris_s"]
    report = Report("subdiv_substitutes", "Substitutes for Loop subdivision vs the limit surface (float32)", cols)
    meshes = load_meshes()
    for name, (V, F) in progress(meshes.items(), "meshes"):
        for level in LEVELS:
            error_rows(report, name, V, F, level, timing=True)
    report.note("max_err / rms_err: per-vertex distance |p_method - p_limit| (same welded vertex, parametric), "
                "relative to the bbox diagonal; geo_max / geo_rms: one-sided distance from each vertex to the "
                "level-L limit mesh (libigl point_mesh_squared_distance), same unit.")
    report.note("nrm_ev_*: angle (degrees) to the exact limit normal over output vertices whose source input "
                "face has an extraordinary corner (the EVs' 1-ring patches): max, 99th percentile, mean; nrm_mean "
                "over all vertices. The max is set by a few vertices on thin folds (on BigGuy: opposite-facing "
                "surface within 0.1-0.3 % of the diagonal, head region), where the vertex normals or M1 "
                "normals of both sides average out; the p99 and mean columns are the robust figures.")
    report.note("BFT = evaluate(plan(level=L)) (L plain steps, shading normals); BFT limit = the truth itself "
                "(its error columns are 0 by construction). host_ms: host precompute (substitutes: on top of "
                "the cached BFT plan of that level). Timings: medians, compile = lower+compile, batch = 16 "
                "animated frames vmapped, ms per frame.")
    try:
        reference_cross_check(report)
    except Exception as e:  # noqa: BLE001 - report what failed instead of hiding the table
        report.note(f"Reference cross-check not run: {type(e).__name__}: {e}")
    by = {(r["mesh"], r["L"], r["method"]): r for r in report.rows}
    speed = ["## Speed", "",
             "ms per frame (one frame, float32) of each substitute and of BFT `evaluate` in the same "
             "run, and the substitute's cost relative to BFT.", "",
             "| mesh | L | BFT (ms) | " + " | ".join(METHODS) + " |",
             "|---|---|---|" + "---|" * len(METHODS)]
    for (mesh, L, method), r in by.items():
        if method == "linear":
            b = by[(mesh, L, "BFT")]["ms_frame"]
            speed.append(f"| {mesh} | {L} | {b:.2f} | " + " | ".join(
                f"{by[(mesh, L, m)]['ms_frame']:.2f} ({by[(mesh, L, m)]['ms_frame'] / b:.2f}x)"
                for m in METHODS) + " |")
    md = report.write(plots=[("errors", plot(report))])
    md.write_text(md.read_text() + "\n" + "\n".join(speed) + "\n")


if __name__ == "__main__":
    main()
