"""Adaptive supersampling vs SSAA, single sample, MSAA-style and FXAA: end-to-end and per-stage
times, shaded samples and quality, on the full grid (issue 16).

One run (``python -m benchmarks.aa``; ``--quick`` for a 160x120 smoke run):

- scenes: the built-in Cornell box (checker floor, glossy blocks) and the textured Spot
  (``../shared/data/scenes/textured/spot``), lights from ``jaxrtg.aa.light_grid``;
- 16 spp (rotated grid) at 640x480 and 1280x720, 8, 64 and 256 lights, every method;
- times per stage from ``RenderStats.timings``: medians of ``--repeat`` calls of ``render`` after a
  first, compiling call, and the end-to-end wall time of ``render`` (median);
- classification also by the classifier before issue 16 (``benchmarks/aa_classify_v1.py``) on the
  same G-buffer in the same run, timed alternately with today's ``classify`` called alone (the
  same-run ratio of the target; the ``classify`` stage inside ``render`` is reported beside it),
  whose clusters must equal today's;
- quality (PSNR, SSIM, FLIP on display-encoded images) against a 64-spp SSAA ground truth of the
  same size with 64 lights, beside the PSNR of the run before issue 16 (``PSNR_BEFORE``); the
  truth is cached in ``out/aa_truth/`` under a key of the jaxrtg sources and the scene's inputs
  (``--no-truth-cache`` recomputes it), so a rerun of the same code does not pay for it again;
- ``--budget``: a configuration takes ``--repeat`` timed calls, or fewer (at least one) once its
  timed calls add up to ``--budget`` seconds (SSAA at 256 lights, 1280x720: about a minute a call);
  the ``timed calls`` column says how many the median is of;
- where the run's time went: wall seconds per step (truth, v1 classifier, each method) and the
  process's peak resident memory, in the notes;
- first calls of every public aa / raster function at the demo's size, each in a fresh process
  (``benchmarks/aa_first_call.py``).

Writes benchmarks/results/aa.md/.json (every row), aa_summary.md (the sections docs/antialiasing.md
quotes: targets, end to end, stages, quality, first calls), aa_strip_*.png (labelled crops) and
aa_lights.png (end-to-end time vs lights for every method).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import RESULTS, SHARED_DATA, Report, machine_info, progress  # noqa: E402

METHODS = ("ssaa", "adaptive", "msaa", "single", "fxaa")
STAGES = ("raster", "classify", "schedule", "shade", "resolve", "post")
COLUMNS = ["scene", "size", "lights", "method", "shaded %", "shaded/px", "PSNR dB", "SSIM", "FLIP",
           "raster s", "classify s", "classify alone s", "classify v1 s", "schedule s", "shade s", "resolve s", "post s", "total s",
           "compile s", "timed calls"]
#: Ground truths (64-spp SSAA, 64 lights) cached here, keyed by the source of jaxrtg and the scene inputs.
TRUTH_CACHE = Path(__file__).resolve().parents[1] / "out" / "aa_truth"
#: PSNR (dB, vs the 64-spp ground truth, 64 lights) of the run before issue 16 (benchmarks/results/aa.json
#: at commit 9007eb9): quality must stay within 0.05 dB of it.
PSNR_BEFORE = {("cornell", "640x480", "ssaa"): 60.85, ("cornell", "640x480", "adaptive"): 60.54,
               ("cornell", "640x480", "msaa"): 56.07, ("cornell", "640x480", "single"): 37.54,
               ("cornell", "640x480", "fxaa"): 38.40, ("spot", "640x480", "ssaa"): 60.35,
               ("spot", "640x480", "adaptive"): 60.29, ("spot", "640x480", "msaa"): 56.03,
               ("spot", "640x480", "single"): 42.90, ("spot", "640x480", "fxaa"): 45.25,
               ("cornell", "1280x720", "ssaa"): 63.99, ("cornell", "1280x720", "adaptive"): 63.75,
               ("cornell", "1280x720", "msaa"): 60.83, ("cornell", "1280x720", "single"): 40.79,
               ("cornell", "1280x720", "fxaa"): 41.36, ("spot", "1280x720", "ssaa"): 61.72,
               ("spot", "1280x720", "adaptive"): 61.70, ("spot", "1280x720", "msaa"): 59.79,
               ("spot", "1280x720", "single"): 45.52, ("spot", "1280x720", "fxaa"): 49.19}
#: Targets of issue 16: end-to-end adaptive vs SSAA at (lights) and classification vs before.
E2E_TARGET = {64: 4.0, 8: 2.5}
CLASSIFY_TARGET = 5.0
PSNR_TOLERANCE = 0.05


def scenes(width, height):
    from jaxrtg.aa import light_grid
    from jaxrtg.scene import cornell_box, load

    cornell = cornell_box(floor_texture="checker", specular_blocks=True, width=width, height=height)
    d = SHARED_DATA / "scenes" / "textured" / "spot"
    spot = load(d / "spot_triangulated.obj", texture=d / "spot_texture.png", width=width, height=height)
    return {"cornell": (cornell, lambda n: light_grid(cornell, n, spread=0.6)),
            "spot": (spot, lambda n: light_grid(spot, n, height=1.6, spread=1.5))}


def run_method(scene, lights, method, repeat, budget=float("inf")):
    """(image, stats with per-stage medians, median end-to-end seconds, compile seconds, timed calls):
    the first call compiles; then ``repeat`` timed calls, or fewer (at least one) once they add up to
    ``budget`` seconds."""
    from jaxrtg.aa import render

    t0 = time.perf_counter()
    render(scene, lights=lights, spp=16, method=method)
    first = time.perf_counter() - t0
    totals, runs = [], []
    while len(totals) < repeat and (not totals or sum(totals) < budget):
        t0 = time.perf_counter()
        img, stats = render(scene, lights=lights, spp=16, method=method)
        totals.append(time.perf_counter() - t0)
        runs.append(stats.timings)
    medians = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    total = statistics.median(totals)
    return img, dataclasses.replace(stats, timings=medians), total, max(0.0, first - total), len(totals)


def _source_key(scene_name, w, h, lights) -> str:
    """Hash of every jaxrtg source file, the scene's input files and the lights: a cached truth is
    reused only for the same code and inputs."""
    import hashlib

    import numpy as np

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(f"{scene_name} {w}x{h} spp=64 ssaa".encode())
    for path in sorted((root / "jaxrtg").rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + path.read_bytes())
    if scene_name == "spot":
        for path in sorted((SHARED_DATA / "scenes" / "textured" / "spot").glob("spot_*")):
            digest.update(path.name.encode() + path.read_bytes())
    for a in (lights.positions, lights.colors, lights.directional):
        digest.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    return digest.hexdigest()[:16]


def ground_truth(scene, scene_name, w, h, lights, use_cache=True):
    """(64-spp SSAA image with these lights, seconds it took, whether it came from the cache)."""
    import numpy as np

    from jaxrtg.aa import render
    from jaxrtg.scene import pack_lights

    path = TRUTH_CACHE / f"{scene_name}_{w}x{h}_{len(lights)}l_64spp_{_source_key(scene_name, w, h, pack_lights(lights))}.npy"
    t0 = time.perf_counter()
    if use_cache and path.exists():
        return np.load(path), time.perf_counter() - t0, True
    truth, _ = render(scene, lights=lights, spp=64, method="ssaa")
    seconds = time.perf_counter() - t0
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npy")
        np.save(tmp, truth)
        tmp.replace(path)
    return truth, seconds, False


def _peak_rss_gib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def classify_pair(scene, lights, repeat):
    """Median seconds of the classifier before issue 16 and of today's ``jaxrtg.aa.classify`` on
    the scene's G-buffer, timed alternately in the same process (the same-run ratio the target
    uses; at least 5 calls each, since one call takes a fraction of a second), and whether their
    clusters are equal."""
    import jax
    import numpy as np

    from benchmarks import aa_classify_v1
    from jaxrtg.aa import classify, scene_tables
    from jaxrtg.raster import gbuffer
    from jaxrtg.scene import pack_lights

    g, tables, packed = gbuffer(scene, spp=16), scene_tables(scene), pack_lights(lights)
    args = dict(materials=scene, textures=tables, lights=packed)
    old = jax.block_until_ready(aa_classify_v1.classify(g, **args))
    new = jax.block_until_ready(classify(g, validate=False, **args))
    times = {"v1": [], "today": []}
    for _ in range(max(repeat, 5)):
        for key, fn in (("v1", lambda: aa_classify_v1.classify(g, **args)),
                        ("today", lambda: classify(g, validate=False, **args))):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times[key].append(time.perf_counter() - t0)
    same = all(np.array_equal(np.asarray(old[k]), np.asarray(getattr(new, k)))
               for k in ("cluster", "rep", "count", "shade", "num_clusters"))
    return statistics.median(times["v1"]), statistics.median(times["today"]), same


def crop_of(name, h, w):
    """Cornell: floor checker, short block and wall edges; Spot: head and texture."""
    if name == "cornell":
        return h * 9 // 16, h * 13 // 16, w * 7 // 16, w * 12 // 16
    return h // 4, h // 4 + h // 3, w // 3, w // 3 + w // 3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="160x120, 8 and 64 lights (smoke run)")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls per configuration (medians)")
    ap.add_argument("--budget", type=float, default=60.0,
                    help="seconds of timed calls per configuration after which no further call is taken "
                         "(at least one is)")
    ap.add_argument("--no-truth-cache", action="store_true",
                    help="recompute the 64-spp ground truths instead of reading out/aa_truth/")
    ap.add_argument("--no-first-calls", action="store_true", help="skip the fresh-process first-call table")
    ap.add_argument("--only-first-calls", action="store_true",
                    help="measure the first calls alone and merge them with the saved grid parts")
    ap.add_argument("--merge-only", action="store_true",
                    help="measure nothing: rewrite aa.md/.json, the summary and the plot from the saved parts")
    ap.add_argument("--sizes", nargs="+", default=None,
                    help="run only these sizes (e.g. 640x480), merging with the other sizes' rows saved by earlier "
                         "runs of this commit (a full grid takes longer than one lock hold)")
    ap.add_argument("--scenes", nargs="+", default=["cornell", "spot"], choices=["cornell", "spot"],
                    help="run only these scenes (merged like --sizes)")
    args = ap.parse_args(argv)

    from jaxrtg.aa.figures import comparison_strip
    from jaxrtg.image import flip, psnr, ssim, to_display, write

    all_sizes = [(160, 120)] if args.quick else [(640, 480), (1280, 720)]
    sizes = all_sizes if not args.sizes else [tuple(int(v) for v in z.split("x")) for z in args.sizes]
    light_counts = (8, 64) if args.quick else (8, 64, 256)
    name = "aa_quick" if args.quick else "aa"
    report = Report(name, "Adaptive supersampling vs SSAA / single / MSAA / FXAA (16 spp)", COLUMNS)
    started = time.perf_counter()
    plan = [] if args.only_first_calls or args.merge_only else [(size, scene) for size in sizes for scene in args.scenes]
    for (w, h), scene_name in progress(plan, "configs"):
        scene, make_lights = scenes(w, h)[scene_name]
        for n in light_counts:
            lights = make_lights(n)
            truth, steps = None, []
            if n == 64:
                truth, seconds, cached = ground_truth(scene, scene_name, w, h, lights, not args.no_truth_cache)
                report.note(f"{scene_name} {w}x{h}: 64-spp SSAA ground truth with 64 lights "
                            + (f"read from {TRUTH_CACHE.relative_to(RESULTS.parents[1])}/ in {seconds:.1f} s"
                               if cached else f"took {seconds:.1f} s (compile included)"))
                steps.append(f"truth {seconds:.0f}")
                ref = to_display(truth)
            t0 = time.perf_counter()
            v1_s, alone_s, same = classify_pair(scene, lights, args.repeat)
            steps.append(f"v1 classifier {time.perf_counter() - t0:.0f}")
            if not same:
                raise AssertionError(f"{scene_name} {w}x{h} {n} lights: clusters differ from the v1 classifier")
            images, heat, notes = {}, {}, {}
            for method in METHODS:
                t0 = time.perf_counter()
                img, stats, total, compile_s, calls = run_method(scene, lights, method, args.repeat, args.budget)
                steps.append(f"{method} {time.perf_counter() - t0:.0f}")
                images[method], heat[method] = img, stats.shaded_per_pixel
                row = {"scene": scene_name, "size": f"{w}x{h}", "lights": n, "method": method,
                       "shaded %": 100 * stats.shaded_fraction, "shaded/px": stats.shaded_samples / (w * h),
                       "PSNR dB": "", "SSIM": "", "FLIP": "", "total s": total, "compile s": compile_s,
                       "timed calls": calls,
                       "classify v1 s": v1_s if method == "adaptive" else "",
                       "classify alone s": alone_s if method == "adaptive" else ""}
                for stage in STAGES:
                    row[f"{stage} s"] = stats.timings.get(stage, "")
                if truth is not None:
                    test = to_display(img)
                    row.update({"PSNR dB": psnr(ref, test), "SSIM": ssim(ref, test), "FLIP": flip(ref, test)})
                    notes[method] = f"{row['PSNR dB']:.1f} dB"
                report.add(**row)
            report.note(f"{scene_name} {w}x{h} {n} lights: wall seconds per step (first call + timed calls): "
                        f"{', '.join(steps)}; peak resident memory so far {_peak_rss_gib():.1f} GiB")
            if truth is not None:
                strip = comparison_strip(images, truth, heat, spp=16, crop=crop_of(scene_name, h, w),
                                         scale=2 if w <= 640 else 1, notes=notes,
                                         title=f"{scene_name} {w}x{h}, 16 spp, 64 lights (crop; PSNR vs 64-spp SSAA)")
                write(RESULTS / f"{name}_strip_{scene_name}_{w}x{h}.png", strip)
    minutes = (time.perf_counter() - started) / 60
    load = os.getloadavg()
    part = {"rows": report.rows, "notes": report.notes + [
        f"{', '.join(f'{w}x{h}' for w, h in sizes)} {', '.join(args.scenes)}: {minutes:.1f} min, {args.repeat} timed "
        f"calls per configuration, commit {_commit()}, "
        f"{time.strftime('%Y-%m-%d %H:%M')}; "
        f"load average at its end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min) on {os.cpu_count()} cores."]}
    for w, h in sizes if plan else ():
        for scene_name in args.scenes:
            keep = {"rows": [r for r in part["rows"] if (r["size"], r["scene"]) == (f"{w}x{h}", scene_name)],
                    "notes": [n for n in part["notes"] if not n.startswith(("cornell ", "spot "))
                              or n.startswith(f"{scene_name} {w}x{h}")]}
            (RESULTS / f"{name}_rows_{w}x{h}_{scene_name}.json").write_text(json.dumps(keep, default=float))
    report.rows, report.notes = [], []
    for w, h in all_sizes:  # this run's parts and earlier runs' other parts, in grid order
        for scene_name in ("cornell", "spot"):
            path = RESULTS / f"{name}_rows_{w}x{h}_{scene_name}.json"
            if path.exists():
                saved = json.loads(path.read_text())
                for r in saved["rows"]:  # parts saved before the budget existed took --repeat calls (3)
                    r.setdefault("timed calls", 3)
                report.rows += saved["rows"]
                report.notes += [n for n in saved["notes"] if n not in report.notes]
    report.note("Times: per-stage medians of the timed calls of render() after a compiling first call (how many: "
                "in each part's note); 'total' is the median end-to-end wall time of render(); 'compile' the first "
                "call's extra time. 'classify v1' is the classifier before issue 16 on the same G-buffer, same run "
                "(identical clusters checked), timed alternately with today's classify called alone ('classify "
                "alone'); the classification target is their ratio.")
    report.note("Quality: against 64-spp SSAA renders of the same size with 64 lights (the 8- and 256-light rows "
                "report times and shaded fractions only).")
    first, saved_first = None, RESULTS / f"{name}_first_calls.json"
    whole = not args.sizes and len(args.scenes) == 2
    if not (args.no_first_calls or args.quick or args.merge_only) and (whole or args.only_first_calls):
        first = first_call_rows()
        saved_first.write_text(json.dumps(first, default=float))
    elif saved_first.exists():
        first = json.loads(saved_first.read_text())
    summary = summary_markdown(report.rows, first, light_counts)
    fig = plot(report.rows)
    report.write(plots=[("lights", fig)] if fig is not None else None)
    (RESULTS / f"{name}_summary.md").write_text(summary)
    print(summary)
    return 0


def _commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                         text=True)
    return out.stdout.strip() or "unknown"


def first_call_rows():
    from benchmarks.aa_first_call import measure

    return measure()


def _classify_alone(row):
    """Today's classifier timed alone beside the v1 one; rows of runs before that column existed
    fall back to the render's classify stage."""
    return row.get("classify alone s") or row["classify s"]


def _ratio(rows, scene, size, n, num="ssaa", den="adaptive", col="total s"):
    by = {r["method"]: r for r in rows if (r["scene"], r["size"], r["lights"]) == (scene, size, n)}
    return by[num][col] / max(by[den][col], 1e-12)


def summary_markdown(rows, first, light_counts) -> str:
    """The sections docs/antialiasing.md copies (benchmarks/sync_docs.py)."""
    info = machine_info()
    configs = sorted({(r["scene"], r["size"]) for r in rows}, key=lambda c: (int(c[1].split("x")[0]), c[0]))
    adaptive = {(r["scene"], r["size"], r["lights"]): r for r in rows if r["method"] == "adaptive"}
    out = ["# Adaptive supersampling: the last benchmark run", "",
           f"`python -m benchmarks.aa`, {info['date']}, {info['cores']} cores, JAX {info['jax']} on "
           f"{', '.join(info['devices'])}. Full rows in `aa.md` / `aa.json`.", ""]
    out += ["## Targets", "", "| target | scene | size | measured | met |", "|---|---|---|---|---|"]
    for scene, size in configs:
        for n, want in sorted(E2E_TARGET.items()):
            if n in light_counts:
                got = _ratio(rows, scene, size, n)
                out.append(f"| end to end adaptive ≥ {want:g}× faster than SSAA, {n} lights | {scene} | {size} | "
                           f"{got:.2f}× | {'yes' if got >= want else '**no**'} |")
    for scene, size in configs:
        for n in light_counts:
            a = adaptive[(scene, size, n)]
            got = a["classify v1 s"] / max(_classify_alone(a), 1e-12)
            out.append(f"| classification ≥ {CLASSIFY_TARGET:g}× faster than before (same clusters), {n} lights | "
                       f"{scene} | {size} | {got:.1f}× | {'yes' if got >= CLASSIFY_TARGET else '**no**'} |")
    for r in rows:
        key = (r["scene"], r["size"], r["method"])
        if r["PSNR dB"] != "" and key in PSNR_BEFORE and r["method"] == "adaptive":
            d = r["PSNR dB"] - PSNR_BEFORE[key]
            out.append(f"| adaptive PSNR within {PSNR_TOLERANCE} dB of before ({PSNR_BEFORE[key]:.2f} dB) | "
                       f"{r['scene']} | {r['size']} | {r['PSNR dB']:.2f} dB ({d:+.2f}) | "
                       f"{'yes' if abs(d) <= PSNR_TOLERANCE else '**no**'} |")
    out += ["", "## End to end (seconds per frame)", "",
            "| scene | size | lights | " + " | ".join(METHODS) + " | SSAA / adaptive |",
            "|---|---|---|" + "---|" * (len(METHODS) + 1)]
    for scene, size in configs:
        for n in light_counts:
            by = {r["method"]: r for r in rows if (r["scene"], r["size"], r["lights"]) == (scene, size, n)}
            out.append(f"| {scene} | {size} | {n} | " + " | ".join(f"{by[m]['total s']:.3f}" for m in METHODS)
                       + f" | {_ratio(rows, scene, size, n):.2f}× |")
    out += ["", "## Adaptive stages (seconds)", "",
            "| scene | size | lights | shaded % | raster | classify | classify alone | classify before | speed-up | "
            "schedule | shade | resolve | total |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for scene, size in configs:
        for n in light_counts:
            a = adaptive[(scene, size, n)]
            out.append(f"| {scene} | {size} | {n} | {a['shaded %']:.1f} | {a['raster s']:.3f} | {a['classify s']:.3f} | "
                       f"{_classify_alone(a):.3f} | {a['classify v1 s']:.3f} | "
                       f"{a['classify v1 s'] / max(_classify_alone(a), 1e-12):.1f}× | "
                       f"{a['schedule s']:.3f} | {a['shade s']:.3f} | {a['resolve s']:.3f} | {a['total s']:.3f} |")
    out += ["", "## Quality (64 lights, against 64-spp SSAA of the same size)", "",
            "| scene | size | method | shaded % | shaded/px | PSNR dB | before | SSIM | FLIP |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["PSNR dB"] != "":
            before = PSNR_BEFORE.get((r["scene"], r["size"], r["method"]))
            out.append(f"| {r['scene']} | {r['size']} | {r['method']} | {r['shaded %']:.1f} | {r['shaded/px']:.2f} | "
                       f"{r['PSNR dB']:.2f} | {'' if before is None else f'{before:.2f}'} | {r['SSIM']:.4f} | "
                       f"{r['FLIP']:.4f} |")
    if first:
        out += ["", "## First calls", "",
                "Each in a fresh process (`benchmarks/aa_first_call.py`): what a user waits for on the first "
                "call (tracing and compiling included) and on the next one.", "",
                "| function | input | first call s | next call s | compile s |", "|---|---|---|---|---|"]
        for r in first:
            out.append(f"| `{r['function']}` | {r['input']} | {r['first s']:.2f} | {r['next s']:.3f} | "
                       f"{r['first s'] - r['next s']:.2f} |")
    return "\n".join(out) + "\n"


def plot(rows):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    configs = sorted({(r["scene"], r["size"]) for r in rows}, key=lambda c: (int(c[1].split("x")[0]), c[0]))
    fig, axes = plt.subplots(1, len(configs), figsize=(4 * len(configs), 3.6), squeeze=False, sharey=True)
    for ax, (scene, size) in zip(axes[0], configs):
        for method in METHODS:
            pts = sorted((r["lights"], r["total s"]) for r in rows
                         if (r["scene"], r["size"], r["method"]) == (scene, size, method))
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=method)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("point lights")
        ax.set_title(f"{scene} {size}, 16 spp")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("end-to-end seconds per frame")
    axes[0][-1].legend(fontsize=8)
    fig.suptitle("render(): end-to-end time vs number of lights (medians)")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    raise SystemExit(main())
