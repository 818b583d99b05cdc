"""Every public symbol of every room is documented (dm_pix style)."""

import inspect

import pytest

import jaxrtg

ROOMS = ["mesh", "scene", "raster", "image", "subdiv", "lod", "aa", "gi"]


@pytest.mark.parametrize("room", ROOMS)
def test_public_symbols_have_docstrings(room):
    module = getattr(jaxrtg, room)
    undocumented = [name for name in getattr(module, "__all__", [])
                    if (inspect.isfunction(obj := getattr(module, name)) or inspect.isclass(obj))
                    and not (obj.__doc__ or "").strip()]
    assert not undocumented, f"jaxrtg.{room}: undocumented public symbols {undocumented}"


def test_input_error_is_a_value_error():
    assert issubclass(jaxrtg.InputError, ValueError)
