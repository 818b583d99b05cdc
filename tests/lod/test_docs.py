"""benchmarks/results/lod.md ends with the Summary and Figures sections that docs/lod.md quotes
(through benchmarks/sync_docs.py): they are what benchmarks/lod_summary.py makes of the run's
rows in lod.json, so the quoted ratios are the measured ones."""

from __future__ import annotations

import json

from benchmarks import lod_summary


def test_summary_sections_are_made_from_the_results_rows():
    md = (lod_summary.RESULTS / "lod.md").read_text()
    res = json.loads((lod_summary.RESULTS / "lod.json").read_text())
    assert md.count(lod_summary.HEADING) == 1
    assert lod_summary.with_sections(md, res) == md, \
        "results/lod.md is stale: run .venv/bin/python -m benchmarks.lod_summary"


def test_figures_span_every_case():
    res = json.loads((lod_summary.RESULTS / "lod.json").read_text())
    steady = [r["ms/frame"] for r in res["rows"] if r["peer"] == lod_summary.STEADY]
    fresh = [r["ms/frame"] for r in res["rows"] if r["peer"] == lod_summary.FRESH]
    ratios = [f / s for f, s in zip(fresh, steady)]
    line = next(x for x in lod_summary.figures(res).splitlines() if "steady-state" in x)
    assert f"{min(ratios):.2f}" in line and f"{max(ratios):.2f}" in line
