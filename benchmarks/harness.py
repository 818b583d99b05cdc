"""Benchmark harness: warm-up, medians of repeated runs, host / compile / steady-state apart.

Every benchmark script builds a :class:`Report`, adds rows with :meth:`Report.add`, times things
with :func:`time_call` / :func:`time_jit`, and ends with :meth:`Report.write`, which writes
``benchmarks/results/<name>.md`` (a Markdown table), ``<name>.json`` and, when asked, PNG plots.
Peers run side by side in the same process so that ratios are measured in the same run.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SHARED_DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()


def block(x):
    """Wait for every JAX array in ``x`` (any pytree) to be computed."""
    import jax

    for leaf in jax.tree_util.tree_leaves(x):
        if hasattr(leaf, "block_until_ready"):
            leaf.block_until_ready()
    return x


@dataclass
class Timing:
    """Seconds: ``median`` of ``runs`` steady-state calls, their ``min`` and ``max``."""

    median: float
    min: float
    max: float
    runs: int

    def ms(self) -> float:
        return self.median * 1e3


def time_call(fn, *args, repeat: int = 5, warmup: int = 1, min_time: float = 0.0, **kwargs) -> Timing:
    """Median wall time of ``fn(*args, **kwargs)`` (results blocked on), after ``warmup`` calls.

    Repeats at least ``repeat`` times and until ``min_time`` seconds have been spent.
    """
    for _ in range(warmup):
        block(fn(*args, **kwargs))
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < repeat or (time.perf_counter() - start) < min_time:
        t0 = time.perf_counter()
        block(fn(*args, **kwargs))
        times.append(time.perf_counter() - t0)
        if len(times) >= 1000:
            break
    return Timing(statistics.median(times), min(times), max(times), len(times))


def time_jit(jitted, *args, repeat: int = 5, **kwargs) -> tuple[float, Timing]:
    """(compile seconds, steady-state :class:`Timing`) of a ``jax.jit`` function.

    Compile time is ``lower(...).compile()`` measured alone; steady state is measured on the
    compiled executable so that no trace or dispatch-cache miss is counted.
    """
    t0 = time.perf_counter()
    compiled = jitted.lower(*args, **kwargs).compile()
    compile_s = time.perf_counter() - t0
    return compile_s, time_call(compiled, *args, repeat=repeat, **kwargs)


def machine_info() -> dict:
    import jax

    return {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "cpu": platform.processor() or platform.machine(),
        "cores": __import__("os").cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def progress(iterable, desc: str, total: int | None = None):
    """A tqdm progress bar on stderr (long benchmark loops show progress)."""
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, leave=False, dynamic_ncols=True)


@dataclass
class Report:
    """Rows of one benchmark, written as Markdown + JSON (+ PNG plots) under benchmarks/results."""

    name: str
    title: str
    columns: list[str]
    rows: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def add(self, **row) -> dict:
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise KeyError(f"row lacks columns {missing}")
        self.rows.append(row)
        return row

    def note(self, text: str) -> None:
        self.notes.append(text)

    def markdown(self) -> str:
        def fmt(v):
            if isinstance(v, float):
                if v == 0 or 1e-3 <= abs(v) < 1e6:
                    return f"{v:.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
                return f"{v:.3e}"
            return str(v)

        lines = [f"# {self.title}", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(fmt(r[c]) for c in self.columns) + " |" for r in self.rows]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        info = machine_info()
        lines += ["", f"Machine: {info['cores']} cores, {info['cpu']}, JAX {info['jax']} on "
                      f"{', '.join(info['devices'])}; {info['date']}."]
        return "\n".join(lines) + "\n"

    def write(self, plots: list[tuple[str, object]] | None = None) -> Path:
        """Write ``<name>.md`` and ``<name>.json``; ``plots`` is [(suffix, matplotlib Figure)]."""
        RESULTS.mkdir(parents=True, exist_ok=True)
        md = RESULTS / f"{self.name}.md"
        md.write_text(self.markdown())
        (RESULTS / f"{self.name}.json").write_text(json.dumps(
            {"name": self.name, "title": self.title, "columns": self.columns, "rows": self.rows,
             "notes": self.notes, "machine": machine_info()}, indent=1, default=float))
        for suffix, fig in plots or []:
            fig.savefig(RESULTS / f"{self.name}_{suffix}.png", dpi=120, bbox_inches="tight")
        print(md.read_text())
        return md


def memory_bandwidth_copy(num_bytes: int, repeat: int = 5) -> float:
    """Bytes/s of a NumPy copy into a preallocated buffer (read + write counted as written bytes)."""
    src = np.ones(num_bytes // 4, np.float32)
    dst = np.empty_like(src)
    t = time_call(np.copyto, dst, src, repeat=repeat)
    return src.nbytes / t.median
