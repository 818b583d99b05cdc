"""The examples in the raster modules' docstrings run and print what they claim."""

import doctest
import importlib

import pytest

MODULES = ["patterns", "plan", "kernel", "attributes", "scene_gbuffer", "splat"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"jaxrtg.raster.{name}")
    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0, result
