"""jaxrtg.aa's public names: documented in docs/, options keyword-only, internals not exported;
render's NumPy twin takes the same arguments."""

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


def test_render_twins_take_the_same_arguments():
    """reference.aa.render takes jaxrtg.aa.render's parameters: the same names, in the same order,
    of the same kinds, with the same defaults (annotations aside), ``progress`` included."""
    import inspect

    import reference.aa as ref

    def params(f):
        return [(p.name, p.kind, p.default) for p in inspect.signature(f).parameters.values()]

    fast, slow = params(room.render), params(ref.render)
    assert fast == slow, {"jaxrtg only": [p for p in fast if p not in slow],
                          "reference only": [p for p in slow if p not in fast]}
    assert ("progress", inspect.Parameter.KEYWORD_ONLY, None) in fast
