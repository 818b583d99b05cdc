"""Checks of a room's public names, shared by the room tests: every name in ``__all__`` is
mentioned in the room's docs pages, and every public function takes its options (parameters
with defaults) keyword-only, except those listed as main inputs."""

from __future__ import annotations

import inspect
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def undocumented(module, pages) -> list[str]:
    """Names of ``module.__all__`` that appear in none of the docs ``pages`` (as `name` or name()."""
    text = "\n".join((DOCS / p).read_text() for p in pages)
    return [name for name in module.__all__ if f"`{name}" not in text and f"{name}(" not in text
            and f".{name}`" not in text]


def positional_options(module, allowed: dict) -> list[str]:
    """``name(param)`` for every public function parameter with a default that is not keyword-only
    (``allowed``: {function name: main inputs that may stay positional})."""
    out = []
    for name in module.__all__:
        obj = getattr(module, name)
        if inspect.isclass(obj) or not callable(obj):
            continue
        for p in inspect.signature(obj).parameters.values():
            if (p.kind == p.POSITIONAL_OR_KEYWORD and p.default is not p.empty
                    and p.name not in allowed.get(name, ())):
                out.append(f"{name}({p.name})")
    return out
