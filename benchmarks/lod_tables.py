"""The figures of ``docs/lod.md``, generated from the committed benchmark results.

``docs/lod.md`` holds blocks between ``<!-- generated: NAME -->`` and ``<!-- end: NAME -->``;
:func:`render` rewrites each from ``benchmarks/results/lod.json`` (``measured``, ``figures``),
``lod_first_call.json`` (``first-call``) and ``lod_ab.json`` (``ab``), so the text cannot drift
from the results (``tests/lod/test_docs.py`` checks that the committed text is what
:func:`render` gives).

    .venv/bin/python -m benchmarks.lod_tables        # rewrite docs/lod.md in place
"""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DOC = ROOT / "docs" / "lod.md"

CUT, CUT2 = "jaxrtg cut", "jaxrtg cut, 2 devices"
STEADY, FRESH = "jaxrtg update, steady state (certified)", "jaxrtg cut (moved views)"
FIRST, AMORTIZED = "jaxrtg update, first after a cut", "jaxrtg update, 1/8 of views (round robin)"
NUMPY, NB1, NB2 = "numpy BFS", "numba DFS 1 thread", "numba DFS 2 threads"


def _load(name: str):
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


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


def measured(res) -> str:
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


def first_call(res) -> str:
    rows: dict = {}
    for r in res["rows"]:
        rows.setdefault(r["step"], {})[r["sizes"]] = r["s"]
    sizes = list(dict.fromkeys(r["sizes"] for r in res["rows"]))
    lines = ["| step | " + " | ".join(f"{s} (s)" for s in sizes) + " |",
             "|---|" + "---|" * len(sizes)]
    for step, vals in rows.items():
        if step in ("pairs", "second update certified"):
            continue
        lines.append(f"| {step} | " + " | ".join(f"{vals.get(s, float('nan')):.2f}"
                                                  for s in sizes) + " |")
    pairs = " / ".join(f"{rows['pairs'][s]:.0f}" for s in sizes if s in rows.get("pairs", {}))
    lines += ["", f"Pairs of the last cut ({' / '.join(sizes)}): {pairs}; "
                  f"{res['machine']['date']}."]
    return "\n".join(lines)


def ab(res) -> str:
    lines = ["| case | row | before (ms) | after (ms) | after / before |", "|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['case'].replace(' x ', ' × ')} | {r['row']} | {r['A ms']:.3g} | "
                     f"{r['B ms']:.3g} | {r['B / A']:.2f} |")
    ratios = [r["B / A"] for r in res["rows"]]
    lines += ["", f"After / before over every row: {min(ratios):.2f}–{max(ratios):.2f} "
                  f"({len(ratios)} rows, {res['rows'][0]['rounds']} alternating rounds each; "
                  f"{res['machine']['date']})."]
    return "\n".join(lines)


BLOCKS = {"measured": ("lod", measured), "figures": ("lod", figures),
          "first-call": ("lod_first_call", first_call), "ab": ("lod_ab", ab)}


def render(text: str) -> str:
    """``text`` with every generated block rewritten from the results (a block whose results
    file is missing is left as it is)."""
    def block(m):
        name = m.group(1)
        source, fn = BLOCKS[name]
        res = _load(source)
        if res is None:
            return m.group(0)
        return f"<!-- generated: {name} -->\n{fn(res)}\n<!-- end: {name} -->"

    return re.sub(r"<!-- generated: ([\w-]+) -->\n(?:.*?\n)?<!-- end: \1 -->", block, text,
                  flags=re.S)


if __name__ == "__main__":
    DOC.write_text(render(DOC.read_text()))
    print(f"rewrote the generated blocks of {DOC}")
