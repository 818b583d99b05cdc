"""Fresh XLA:CPU buffers with 4 KiB pages vs transparent huge pages (2 MiB) vs a kept heap, same workloads.

XLA:CPU takes every output and temporary buffer from glibc's ``malloc``; blocks above glibc's
mmap threshold (at most 32 MiB) are fresh ``mmap`` regions, so every call faults in its large
outputs page by page. Where the kernel's transparent huge pages are in ``madvise`` mode (the
common default), ``GLIBC_TUNABLES=glibc.malloc.hugetlb=1`` makes glibc ask for huge pages, and
a fault then maps 2 MiB instead of 4 KiB. The third setting, a "kept heap"
(``glibc.malloc.mmap_max=0:glibc.malloc.arena_max=1:glibc.malloc.trim_threshold=<2^64-1>``), takes
every block from one heap that is never given back to the kernel: a freed block's pages are reused
by the next call's buffers, already faulted in (the process keeps its peak memory). Tunables are
read when the process starts, so the settings cannot run in one process: each round runs one child
process per setting, alternately (in the order of ``SETTINGS``), and the table gives the medians
over the rounds of each child's median steady-state time (compile excluded), and their ratios to
4 KiB pages.

Workloads:

- the rasterizer's write-only roofline at 1280x720, 16 spp (tri_id + depth + bary, 295 MB, into
  fresh buffers), as in ``benchmarks/raster.py``;
- ``rasterize`` of the 81,920-triangle icosphere at 1280x720, 16 spp (``benchmarks/raster.py``'s scene);
- ``aa.render`` of Spot at 640x480, 16 spp, 8 lights, adaptive and SSAA (``benchmarks/aa.py``'s scene).

Each child also reports ``AnonHugePages`` of ``/proc/self/smaps_rollup`` at its end (kB), the
evidence that the setting took effect.

    python -m benchmarks.pages [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.harness import Report

ROOT = Path(__file__).resolve().parents[1]
#: glibc tunables of each setting; the first is the default every ratio is taken against.
SETTINGS = {"4 KiB pages": {}, "huge pages": {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"},
            "kept heap": {"GLIBC_TUNABLES": "glibc.malloc.mmap_max=0:glibc.malloc.arena_max=1:"
                                            "glibc.malloc.trim_threshold=18446744073709551615"}}
WORKLOADS = ["write-only roofline 1280x720x16", "rasterize icosphere 1280x720x16",
             "aa.render adaptive spot 640x480 8 lights", "aa.render ssaa spot 640x480 8 lights"]
THP = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def _median_ms(fn, repeat):
    import jax

    jax.block_until_ready(fn())  # compile
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def child(repeat: int) -> dict:
    """Time every workload in this process; returns {workload: ms, "AnonHugePages kB": ...}."""
    import jax.numpy as jnp

    from benchmarks.aa import scenes as aa_scenes
    from benchmarks.raster import H, W, write_only
    from benchmarks.raster import scenes as raster_scenes
    from jaxrtg.aa import render
    from jaxrtg.raster import rasterize

    inputs = (jnp.zeros((H, W, 16), jnp.int32), jnp.ones((H, W, 16), jnp.float32))
    out = {WORKLOADS[0]: _median_ms(lambda: write_only(*inputs), repeat)}
    _, v, f, cam, _ = raster_scenes()[0]
    out[WORKLOADS[1]] = _median_ms(lambda: rasterize(v, f, cam, spp=16), repeat)
    scene, make_lights = aa_scenes(640, 480)["spot"]
    lights = make_lights(8)
    for key, method in ((WORKLOADS[2], "adaptive"), (WORKLOADS[3], "ssaa")):
        out[key] = _median_ms(lambda: render(scene, lights=lights, spp=16, method=method)[0], max(3, repeat // 2))
    rollup = Path("/proc/self/smaps_rollup")
    text = rollup.read_text() if rollup.exists() else ""
    out["AnonHugePages kB"] = next((int(line.split()[1]) for line in text.splitlines()
                                    if line.startswith("AnonHugePages:")), -1)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="child processes per setting (alternating)")
    ap.add_argument("--repeat", type=int, default=5, help="timed calls per workload in a child")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.repeat)))
        return 0
    mode = THP.read_text().strip() if THP.exists() else "unknown (no sysfs entry)"
    runs = {name: [] for name in SETTINGS}
    started, load0 = time.perf_counter(), os.getloadavg()[0]
    for r in range(args.rounds):
        for name, extra in SETTINGS.items():
            env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"} | extra
            done = subprocess.run([sys.executable, "-m", "benchmarks.pages", "--child", "--repeat", str(args.repeat)],
                                  cwd=ROOT, env=env, capture_output=True, text=True, check=True)
            runs[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(f"round {r + 1}/{args.rounds} {name}: {runs[name][-1]}", file=sys.stderr, flush=True)
    report = Report("pages", "Fresh XLA:CPU buffers: 4 KiB pages vs transparent huge pages (glibc.malloc.hugetlb=1) "
                    "vs a kept heap (no mmap, no trim)",
                    ["workload"] + [f"{name} ms" for name in SETTINGS] + [f"4 KiB / {name}" for name in list(SETTINGS)[1:]])
    med = {name: {k: statistics.median(run[k] for run in rs) for k in rs[0]} for name, rs in runs.items()}
    base = list(SETTINGS)[0]
    for w in WORKLOADS:
        report.add(workload=w, **{f"{name} ms": med[name][w] for name in SETTINGS},
                   **{f"4 KiB / {name}": med[base][w] / med[name][w] for name in list(SETTINGS)[1:]})
    report.note(f"Medians over {args.rounds} child processes per setting, run alternately; each child's figure is the "
                f"median of {args.repeat} steady-state calls (aa.render: {max(3, args.repeat // 2)}) after a compiling call.")
    report.note(f"Transparent huge pages on this machine: `{mode}`. AnonHugePages at each child's end (kB, median): "
                + ", ".join(f"{name} {med[name]['AnonHugePages kB']:.0f}" for name in SETTINGS) + ".")
    load1 = os.getloadavg()
    report.note(f"{(time.perf_counter() - started) / 60:.1f} min; load average {load0:.1f} at the start, "
                f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} (1/5/15 min) at the end, on {os.cpu_count()} cores.")
    report.write(plots=[("bars", _plot(med))])
    return 0


def _plot(med):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(9, 4.5))
    x = np.arange(len(WORKLOADS))
    width = 0.8 / len(SETTINGS)
    for i, name in enumerate(SETTINGS):
        ax.bar(x + (i - (len(SETTINGS) - 1) / 2) * width, [med[name][w] for w in WORKLOADS], width, label=name)
    ax.set_xticks(x, [w.replace(" 1280", "\n1280").replace(" spot", "\nspot") for w in WORKLOADS], fontsize=8)
    ax.set_ylabel("steady-state ms per call (median)")
    ax.set_yscale("log")
    ax.set_title("Fresh XLA:CPU buffers: 4 KiB pages vs 2 MiB transparent huge pages vs a kept heap")
    ax.legend()
    return fig


if __name__ == "__main__":
    raise SystemExit(main())
