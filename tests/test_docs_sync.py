"""The docs' benchmark tables are the committed results (benchmarks/sync_docs.py)."""

import pytest

from benchmarks import sync_docs


def test_docs_quote_the_committed_results():
    stale = [str(p) for p in sync_docs.pages() if sync_docs.synced(p.read_text(), where=str(p)) != p.read_text()]
    assert not stale, f"docs out of date with benchmarks/results: {stale}; run `python -m benchmarks.sync_docs`"


TEXT = """# Title

intro

## Summary
| a | b |
|---|---|
| 1 | 2 |

### Detail
more

## Other
x
"""


def test_sections_by_slug_and_whole_file():
    assert sync_docs.section(TEXT, "summary", where="t") == "| a | b |\n|---|---|\n| 1 | 2 |\n\n### Detail\nmore\n"
    assert sync_docs.section(TEXT, "detail", where="t") == "more\n"
    assert sync_docs.section(TEXT, None, where="t").startswith("intro\n")
    with pytest.raises(KeyError, match="no section #nothing"):
        sync_docs.section(TEXT, "nothing", where="t")
    assert sync_docs.slug("Steady update vs fresh cut (ms)") == "steady-update-vs-fresh-cut-ms"


def test_blocks_are_replaced_and_missing_files_named(tmp_path, monkeypatch):
    (tmp_path / "x.md").write_text(TEXT)
    monkeypatch.setattr(sync_docs, "RESULTS", tmp_path)
    page = "before\n<!-- results: x.md#other -->\nold\n<!-- /results -->\nafter\n"
    assert sync_docs.synced(page) == "before\n<!-- results: x.md#other -->\nx\n<!-- /results -->\nafter\n"
    with pytest.raises(FileNotFoundError, match="y.md not found"):
        sync_docs.synced("<!-- results: y.md -->\n<!-- /results -->")
