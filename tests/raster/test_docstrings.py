"""The examples in the raster modules' docstrings run and print what they claim."""

import doctest
import importlib

import pytest

MODULES = ["patterns", "plan", "driver", "attributes", "scene_gbuffer", "splat"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"jaxrtg.raster.{name}")
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0, result


def test_public_names_are_documented_and_options_keyword_only():
    import jaxrtg.raster as room
    from tests.api_conventions import positional_options, undocumented

    assert not undocumented(room, ["raster.md"]), undocumented(room, ["raster.md"])
    # The camera of gbuffer is the scene's own by default: a main input, not an option.
    assert not positional_options(room, {"gbuffer": ("camera",)}), positional_options(room, {})
