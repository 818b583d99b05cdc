"""Copy benchmark tables into the docs, so the figures the docs quote are the measured ones.

A page in ``docs/`` marks where a results table goes::

    <!-- results: lod.md#summary -->
    ...(replaced by the section "## Summary" of benchmarks/results/lod.md)...
    <!-- /results -->

``lod.md`` alone copies the whole file but its title; ``lod.md#summary`` copies the body of the
section whose heading slug is ``summary`` (headings of any level; the slug is the heading in
lower case, runs of other characters than letters and digits turned into ``-``), up to the next
heading of the same or a higher level. Benchmark scripts write such sections into their
results; ``python -m benchmarks.sync_docs`` (run by ``benchmarks/run_all.py`` after the
benchmarks) rewrites the marked blocks, and ``tests/test_docs_sync.py`` fails when a page is out
of date.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DOCS = ROOT / "docs"

_BLOCK = re.compile(r"(<!-- results: (?P<ref>[^ ]+) -->\n)(?P<body>.*?)(<!-- /results -->)", re.S)
_HEADING = re.compile(r"^(#+)\s+(.*)$")


def slug(heading: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", heading.lower()).strip("-")


def section(text: str, anchor: str | None, *, where: str) -> str:
    """The body of the section ``anchor`` of a Markdown text (the whole text but its first
    heading when ``anchor`` is None), stripped, ending with one newline."""
    lines = text.splitlines()
    if anchor is None:
        body = lines[1:] if lines and _HEADING.match(lines[0]) else lines
        return "\n".join(body).strip() + "\n"
    for i, line in enumerate(lines):
        m = _HEADING.match(line)
        if m and slug(m.group(2)) == anchor:
            level, body = len(m.group(1)), []
            for rest in lines[i + 1:]:
                n = _HEADING.match(rest)
                if n and len(n.group(1)) <= level:
                    break
                body.append(rest)
            return "\n".join(body).strip() + "\n"
    raise KeyError(f"{where}: no section #{anchor}")


def synced(page: str, *, where: str = "page") -> str:
    """``page`` with every results block replaced by its current table."""

    def fill(m: re.Match) -> str:
        name, _, anchor = m.group("ref").partition("#")
        source = RESULTS / name
        if not source.is_file():
            raise FileNotFoundError(f"{where}: results file {source} not found")
        return m.group(1) + section(source.read_text(), anchor or None, where=f"{where} -> {name}") + m.group(4)

    return _BLOCK.sub(fill, page)


def pages() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


def main(argv: list[str] | None = None) -> int:
    check = "--check" in (argv if argv is not None else sys.argv[1:])
    stale = []
    for path in pages():
        text = path.read_text()
        new = synced(text, where=str(path.relative_to(ROOT)))
        if new != text:
            stale.append(path.relative_to(ROOT))
            if not check:
                path.write_text(new)
    verb = "out of date" if check else "updated"
    for p in stale:
        print(f"{verb}: {p}")
    return 1 if (check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
