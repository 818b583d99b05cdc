"""docs/lod.md's figures are the committed benchmark results': every generated block is what
benchmarks/lod_tables.py makes of benchmarks/results/lod*.json (rerun it after a benchmark)."""

from __future__ import annotations

import re

from benchmarks import lod_tables


def test_generated_blocks_match_the_results_files():
    text = lod_tables.DOC.read_text()
    names = re.findall(r"<!-- generated: ([\w-]+) -->", text)
    assert sorted(names) == sorted(lod_tables.BLOCKS), names
    for name in names:
        source = lod_tables.BLOCKS[name][0]
        assert (lod_tables.RESULTS / f"{source}.json").exists(), f"{source}.json missing"
    assert lod_tables.render(text) == text, \
        "docs/lod.md is stale: run .venv/bin/python -m benchmarks.lod_tables"


def test_render_rewrites_a_stale_block():
    text = "a\n<!-- generated: figures -->\nold figures\n<!-- end: figures -->\nb\n"
    out = lod_tables.render(text)
    assert "old figures" not in out and out.startswith("a\n") and out.endswith("b\n")
    assert "steady-state `update` vs a fresh cut" in out
