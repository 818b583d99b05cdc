"""jaxrtg.aa's public names: documented in docs/, options keyword-only, internals not exported."""

import jaxrtg.aa as room
from tests.api_conventions import positional_options, undocumented

PAGES = ["antialiasing.md", "texture_filtering.md"]


def test_public_names_are_documented():
    assert not undocumented(room, PAGES), undocumented(room, PAGES)


def test_options_are_keyword_only():
    # render's camera and lights default to the scene's own: main inputs, as in reference.aa.render.
    assert not positional_options(room, {"render": ("camera", "lights")}), positional_options(room, {})


def test_internals_are_not_exported():
    assert not {"box_filter", "resolve_thresholds", "material_flags", "texture_flags_of"} & set(room.__all__)
