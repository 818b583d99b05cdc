"""The summary sections of ``benchmarks/results/lod.md``, computed from its rows.

``benchmarks/lod.py`` ends its results Markdown with two sections made here from the run's rows
(``lod.json``): "Summary" (a table per case: the peers side by side, the ratios the targets
name, compile times) and "Figures" (the ranges over the cases). ``docs/lod.md`` quotes them
through ``benchmarks/sync_docs.py`` (``<!-- results: lod.md#summary -->``), so the docs'
figures are the measured ones; ``tests/lod/test_docs.py`` checks that the sections are what
this module makes of ``lod.json``.

    .venv/bin/python -m benchmarks.lod_summary    # rewrite the sections of lod.md from lod.json
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
#: Where the sections start in ``lod.md`` (everything from here on is rewritten).
HEADING = "## Summary"

CUT, CUT2 = "jaxrtg cut", "jaxrtg cut, 2 devices"
STEADY, FRESH = "jaxrtg update, steady state (certified)", "jaxrtg cut (moved views)"
FIRST, AMORTIZED = "jaxrtg update, first after a cut", "jaxrtg update, 1/8 of views (round robin)"
NUMPY, NB1, NB2 = "numpy BFS", "numba DFS 1 thread", "numba DFS 2 threads"


def _cases(res) -> dict:
    """{case: {peer: row}} in the results' order."""
    out: dict = {}
    for r in res["rows"]:
        out.setdefault(r["case"], {})[r["peer"]] = r
    return out


def _loop_peer(rows: dict):
    return next((p for p in rows if p.startswith("jaxrtg update, ") and p.endswith("loop")), None)


def _ms(r) -> str:
    t = r["ms/frame"]
    return f"{t:.3g}" if t < 100 else f"{t:.0f}"


def _span(vals, fmt="{:.2f}") -> str:
    lo, hi = min(vals), max(vals)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else \
        f"{fmt.format(lo)}–{fmt.format(hi)}"


def summary(res) -> str:
    cases = _cases(res)
    loop = _loop_peer(next(iter(cases.values())))
    head = ["case (surfels × views)", "nodes/view", "cut, 1 device", "cut, 2 devices",
            "NumPy BFS", "numba 1 thr", "numba 2 thr", "cut vs NumPy",
            "vs numba-2 (1 / 2 dev.)", "steady update (vs fresh cut)",
            f"{loop.split(', ')[1]} (vs fresh)" if loop else None, "1/8 amortized (vs fresh)",
            "first update", "compile s: cut / update / certified"]
    head = [h for h in head if h]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for case, r in cases.items():
        fresh = r[FRESH]["ms/frame"]
        cells = [case.replace(" x ", " × "), f"{r[CUT]['nodes/view']:.0f}",
                 f"{_ms(r[CUT])} ({r[CUT]['M tests/s']:.0f})",
                 f"{_ms(r[CUT2])} ({r[CUT2]['M tests/s']:.0f})" if CUT2 in r else "–",
                 _ms(r[NUMPY]), _ms(r[NB1]), _ms(r[NB2]),
                 f"{r[NUMPY]['ms/frame'] / r[CUT]['ms/frame']:.1f}×",
                 f"{r[NB2]['ms/frame'] / r[CUT]['ms/frame']:.2f}× / "
                 + (f"{r[NB2]['ms/frame'] / r[CUT2]['ms/frame']:.2f}×" if CUT2 in r else "–"),
                 f"{_ms(r[STEADY])} (**{fresh / r[STEADY]['ms/frame']:.2f}×**)"]
        if loop:
            cells.append(f"{_ms(r[loop])} ({fresh / r[loop]['ms/frame']:.2f}×)")
        cells += [f"{_ms(r[AMORTIZED])} ({fresh / r[AMORTIZED]['ms/frame']:.2f}×)", _ms(r[FIRST]),
                  f"{r[CUT]['compile s']:.1f} / {r[FIRST]['compile s']:.1f} / "
                  f"{r[STEADY]['compile s']:.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figures(res) -> str:
    cases = _cases(res).values()
    loop = _loop_peer(next(iter(cases)))

    def ratio(num, den):
        return [r[num]["ms/frame"] / r[den]["ms/frame"] for r in cases if num in r and den in r]

    items = [
        ("`cut` vs the NumPy breadth-first peer", _span(ratio(NUMPY, CUT), "{:.1f}") + "×"),
        ("1-device `cut` vs numba on two threads", _span(ratio(NB2, CUT)) + "×"),
        ("2-device `cut` vs numba on two threads", _span(ratio(NB2, CUT2)) + "×"),
        ("steady-state `update` vs a fresh cut of the same views", _span(ratio(FRESH, STEADY))
         + "×"),
        ("first `update` after a cut (it tests every item), its time over a fresh cut's",
         _span(ratio(FIRST, FRESH)) + "×"),
        ("1/8 amortized `update` vs a fresh cut", _span(ratio(FRESH, AMORTIZED)) + "×"),
    ]
    if loop:
        items.append((f"`update` in a {loop.split(', ')[1]} vs a fresh cut",
                      _span(ratio(FRESH, loop)) + "×"))
    items += [
        ("compile of the cut program", _span([r[CUT]["compile s"] for r in cases], "{:.1f}")
         + " s"),
        ("compile of the update programs (without / with certificates)",
         _span([r[FIRST]["compile s"] for r in cases], "{:.1f}") + " s / "
         + _span([r[STEADY]["compile s"] for r in cases], "{:.1f}") + " s"),
    ]
    date = res["machine"]["date"]
    return "\n".join([f"From `benchmarks/results/lod.json` ({date}), over its cases:", ""]
                     + [f"- {what}: {val}" for what, val in items])


def sections(res) -> str:
    """The "Summary" and "Figures" sections (Markdown) of the results ``res`` (``lod.json``)."""
    return f"{HEADING}\n\n{summary(res)}\n\n## Figures\n\n{figures(res)}\n"


def with_sections(markdown: str, res) -> str:
    """``markdown`` (the report's ``lod.md``) with its sections from :data:`HEADING` on made
    anew from ``res``."""
    head = markdown.split("\n" + HEADING + "\n")[0].rstrip("\n")
    return f"{head}\n\n{sections(res)}"


def write(results=RESULTS) -> None:
    """Rewrite the sections of ``results/lod.md`` from ``results/lod.json``."""
    md = results / "lod.md"
    res = json.loads((results / "lod.json").read_text())
    md.write_text(with_sections(md.read_text(), res))


if __name__ == "__main__":
    write()
    print(f"rewrote the summary sections of {RESULTS / 'lod.md'}")
