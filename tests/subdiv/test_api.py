"""The subdiv room's public names: documented in docs/subdivision.md, options keyword-only,
internals out of ``__all__``, and the docstring examples of its modules run as written."""

from __future__ import annotations

import doctest
import importlib

import pytest

import jaxrtg.subdiv as room

MODULES = ["plan", "evaluate", "adaptive", "stencil", "tables", "refine", "substitutes"]


def test_public_names_are_documented_and_options_keyword_only():
    from tests.api_conventions import positional_options, undocumented

    assert not undocumented(room, ["subdivision.md"]), undocumented(room, ["subdivision.md"])
    assert not positional_options(room, {}), positional_options(room, {})


def test_internals_are_not_public():
    for name in ("Group", "NormalTable", "loop_step", "beta_weight", "limit_stencil", "Level",
                 "evaluate_into", "empty_output", "build_table", "output_size"):
        assert name not in room.__all__


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"jaxrtg.subdiv.{name}")
    result = doctest.testmod(module)
    assert result.failed == 0, result
