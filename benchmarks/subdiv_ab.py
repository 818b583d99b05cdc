"""Same-run A/B of the subdivision evaluation against an earlier commit (no speed loss check).

The earlier commit's ``jaxrtg`` package is exported (``git archive``) into a temporary folder and
renamed ``jaxrtg_old`` (its imports rewritten), so both implementations live in one process. For
every case the two are timed in alternating short rounds (A, B, A, B, ...), so the machine's
load, which moves a lot on this shared 2-core host, hits both alike; the result is the median
of the per-round ratios B/A, next to the median times. Within 10 % is the target.

A's frame loop is its pooled ``evaluate(plan, V)`` (results recycled by reference count) and its
``evaluate_into``; B's is ``evaluate(plan, V, out=previous)`` (explicit donation); "fresh" is A's
``recycle=False`` and B's ``evaluate`` without ``out``. The substitutes (linear, QAS) are timed
the same way on both sides. Loop on BigGuy, float32, one frame and 16 frames.

Run: ``flock /work/locks/heavy .venv/bin/python benchmarks/subdiv_ab.py [COMMIT]`` (default: the
commit before the explicit-donation API, 9007eb9). Writes ``benchmarks/results/subdiv_ab.{md,json}``.
"""

from __future__ import annotations

import io
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.harness import SHARED_DATA, Report, block  # noqa: E402

BASE = "9007eb9"
ROUNDS = 9
CASES = [(3, 1), (4, 1), (5, 1), (3, 16), (4, 16)]


def export_old(commit: str, folder: Path) -> None:
    """``jaxrtg`` of ``commit`` as the package ``jaxrtg_old`` in ``folder``."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "jaxrtg"], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(folder)
    (folder / "jaxrtg").rename(folder / "jaxrtg_old")
    for path in (folder / "jaxrtg_old").rglob("*.py"):
        path.write_text(re.sub(r"\bjaxrtg\b(?!_old)", "jaxrtg_old", path.read_text()))


def rounds(fa, fb, n=ROUNDS, calls=5):
    """Alternating rounds of ``calls`` calls each: (median ms A, median ms B, median ratio B/A)."""
    ta, tb = [], []
    for f in (fa, fb, fa, fb):      # warm-up
        block(f())
    for _ in range(n):
        for f, out in ((fa, ta), (fb, tb)):
            t0 = time.perf_counter()
            for _ in range(calls):
                block(f())
            out.append((time.perf_counter() - t0) / calls * 1e3)
    return statistics.median(ta), statistics.median(tb), statistics.median(b / a for a, b in zip(ta, tb))


def main(argv=None) -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np

    argv = sys.argv[1:] if argv is None else argv
    base = argv[0] if argv else BASE
    with tempfile.TemporaryDirectory() as tmp:
        export_old(base, Path(tmp))
        sys.path.insert(0, tmp)
        import jaxrtg
        import jaxrtg_old

        m = jaxrtg.mesh.load(SHARED_DATA / "meshes" / "loop" / "bigguy_tri.obj")
        V0 = np.asarray(m.vertices, np.float32)
        rep = Report("subdiv_ab", f"Subdivision evaluate: this checkout (B) vs {base} (A), same "
                     "process, alternating rounds, BigGuy Loop, float32",
                     ["case", "row", "A_ms", "B_ms", "B_over_A"])
        for L, T in CASES:
            pa = jaxrtg_old.subdiv.plan(m.faces, level=L)
            pb = jaxrtg.subdiv.plan(m.faces, level=L)
            rng = np.random.default_rng(0)
            V = jnp.asarray(V0 if T == 1 else V0[None] + rng.normal(scale=1e-3, size=(T,) + V0.shape)
                            .astype(np.float32))
            sa = [jaxrtg_old.subdiv.empty_output(pa, V)]
            sb = [block(jaxrtg.subdiv.evaluate(pb, V))]

            def a_donated():
                sa[0] = jaxrtg_old.subdiv.evaluate_into(pa, V, sa[0])
                return sa[0]

            def b_donated():
                sb[0] = jaxrtg.subdiv.evaluate(pb, V, out=sb[0])
                return sb[0]

            pairs = {"frame loop (A pool, B out=)": (lambda: jaxrtg_old.subdiv.evaluate(pa, V), b_donated),
                     "donated (A evaluate_into, B out=)": (a_donated, b_donated),
                     "fresh output": (lambda: jaxrtg_old.subdiv.evaluate(pa, V, recycle=False),
                                      lambda: jaxrtg.subdiv.evaluate(pb, V))}
            if T == 1 and L == 4:
                for meth in ("linear", "qas"):
                    fa = jax.jit(lambda v, m_=meth: jaxrtg_old.subdiv.substitute(v, m.faces, method=m_, level=L))
                    fb = jax.jit(lambda v, m_=meth: jaxrtg.subdiv.substitute(v, m.faces, method=m_, level=L))
                    pairs[f"substitute {meth}"] = (lambda f=fa: f(V), lambda f=fb: f(V))
            for row, (fa, fb) in pairs.items():
                a, b, ratio = rounds(fa, fb)
                rep.add(case=f"L={L}, {T} frame{'s' if T > 1 else ''}", row=row, A_ms=a / T,
                        B_ms=b / T, B_over_A=ratio)
                print(rep.rows[-1], flush=True)
    rep.note(f"ms per frame: medians of {ROUNDS} rounds of 5 calls, A and B alternating in one "
             "process; B_over_A: median of the per-round ratios (< 1.1: within 10 %).")
    rep.write()


if __name__ == "__main__":
    main()
