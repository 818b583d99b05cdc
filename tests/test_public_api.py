"""Every room's public names, checked the same way: exported names are documented in the room's
docs page(s), have docstrings that name each of their parameters, and take options (parameters
with defaults) keyword-only except the main inputs listed here; the package's top level exports
the rooms and the error types."""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

import jaxrtg
from tests.api_conventions import positional_options, undocumented

# room -> (docs pages, {function: parameters with defaults that are main inputs, not options})
_POLYGONS = ("face_sizes",)  # (F, k) padded faces + their sizes are one input: the polygon mesh
ROOMS = {
    "mesh": (["mesh.md"], {
        # the generators' sizes are what they generate, as in numpy.zeros(shape)
        "torus": ("n_major", "n_minor", "major", "minor"), "grid": ("nx", "ny"),
        **{f: _POLYGONS for f in ("triangle_fans", "edges", "one_rings", "valences",
                                   "vertex_faces", "boundary_vertices", "boundary_loops",
                                   "connected_components", "extraordinary_vertices",
                                   "nonmanifold_vertices")}}),
    "scene": (["scene.md"], {"checker_texture": ("size", "checks"), "warn_if_unlit": ("lights",)}),
    "image": (["scene.md"], {}),
    "raster": (["raster.md"], {"gbuffer": ("camera",)}),
    "subdiv": (["subdivision.md"], {}),
    # the cut's threshold tau is, with the views, what a cut is of (every caller passes it)
    "lod": (["lod.md"], {"surfels_from_mesh": ("count",), "cut": ("tau",), "update": ("tau",)}),
    "aa": (["antialiasing.md", "texture_filtering.md"], {"render": ("camera", "lights")}),
    "gi": (["gi.md"], {"render": ("camera",)}),
}


def _functions(room):
    module = importlib.import_module(f"jaxrtg.{room}")
    for name in module.__all__:
        obj = getattr(module, name)
        if inspect.isfunction(obj):
            yield name, obj


def _unnamed_parameters(function) -> list[str]:
    """Parameters of ``function`` its docstring never mentions (``_``-prefixed ones are private)."""
    doc = inspect.getdoc(function) or ""
    return [p for p in inspect.signature(function).parameters
            if not p.startswith("_") and not re.search(rf"\b{re.escape(p)}\b", doc)]


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_public_names_are_documented(room):
    module = importlib.import_module(f"jaxrtg.{room}")
    pages, _ = ROOMS[room]
    assert module.__all__, f"jaxrtg.{room} exports nothing"
    missing = undocumented(module, pages)
    assert not missing, f"jaxrtg.{room} names absent from docs/{pages}: {missing}"


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_every_exported_name_exists(room):
    module = importlib.import_module(f"jaxrtg.{room}")
    assert [n for n in module.__all__ if not hasattr(module, n)] == []
    assert len(set(module.__all__)) == len(module.__all__), "duplicate names in __all__"


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_options_are_keyword_only(room):
    module = importlib.import_module(f"jaxrtg.{room}")
    _, main_inputs = ROOMS[room]
    assert positional_options(module, main_inputs) == []


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_docstrings_name_every_parameter(room):
    bad = {name: _unnamed_parameters(f) for name, f in _functions(room)}
    bad = {name: params for name, params in bad.items() if params}
    assert bad == {}, f"jaxrtg.{room}: parameters their docstrings do not name: {bad}"


@pytest.mark.parametrize("room", sorted(ROOMS))
def test_public_functions_and_classes_have_docstrings(room):
    module = importlib.import_module(f"jaxrtg.{room}")
    bare = [n for n in module.__all__
            if (inspect.isfunction(getattr(module, n)) or inspect.isclass(getattr(module, n)))
            and not inspect.getdoc(getattr(module, n))]
    assert bare == []


def test_top_level_exports_the_rooms_and_errors():
    assert set(ROOMS) <= set(jaxrtg.__all__)
    assert issubclass(jaxrtg.InputError, ValueError)
    for name in jaxrtg.__all__:
        assert hasattr(jaxrtg, name), name


def test_the_check_can_fail():
    def f(points, *, tau=1.0):
        """Uses ``points`` only."""

    assert _unnamed_parameters(f) == ["tau"]
