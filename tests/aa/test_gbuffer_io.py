"""G-buffer EXR files: round trip through OpenImageIO, selection by name, bad files."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

import jaxrtg
from jaxrtg.aa import read_gbuffer, write_gbuffer
from jaxrtg.aa.gbuffer_io import channel_names

FIELDS = ("tri_id", "material_id", "depth", "position", "normal", "uv", "duv_dx", "duv_dy", "sample_offsets")


@pytest.fixture(scope="module")
def g16(tiny_gbuffers):
    """The room's tiny 16-spp G-buffer (tests/aa/conftest.py: no compile of its own)."""
    return tiny_gbuffers[16]


def test_round_trip_is_exact(g16, tmp_path):
    path = tmp_path / "g.exr"
    write_gbuffer(path, g16)
    back = read_gbuffer(path)
    for f in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(back, f)), np.asarray(getattr(g16, f)), err_msg=f)
    assert back.pattern == g16.pattern


def test_file_is_plain_multichannel_exr(g16, tmp_path):
    # Another tool (OpenImageIO itself) sees named channels, readable one by one.
    path = tmp_path / "g.exr"
    write_gbuffer(path, g16)
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    names = list(spec.channelnames)
    pixels = inp.read_image("float").reshape(spec.height, spec.width, -1)
    inp.close()
    assert sorted(names) == sorted(channel_names(16))
    np.testing.assert_array_equal(pixels[..., names.index("S02.N.y")], np.asarray(g16.normal)[:, :, 2, 1])


def _write_channels(path, channels: dict, offsets="0.25 0.25 0.75 0.75"):
    names = list(channels)
    h, w = next(iter(channels.values())).shape
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    if offsets is not None:
        spec.attribute("jaxrtg:sample_offsets", offsets)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.stack([channels[n] for n in names], axis=-1).astype(np.float32))
    out.close()


def _full(spp):
    return {n: np.ones((3, 4), np.float32) for n in channel_names(spp)}


def test_foreign_file_with_reordered_channels(tmp_path):
    chans = _full(2)
    chans["S01.N.z"] = np.full((3, 4), 0.5, np.float32)
    chans = dict(reversed(list(chans.items())))  # written in another order
    _write_channels(tmp_path / "f.exr", chans)
    g = read_gbuffer(tmp_path / "f.exr")
    assert g.normal.shape == (3, 4, 2, 3)
    assert np.all(np.asarray(g.normal)[:, :, 1, 2] == 0.5) and np.all(np.asarray(g.normal)[:, :, 0, 2] == 1.0)


def test_missing_channels(tmp_path):
    chans = _full(2)
    del chans["S01.N.x"], chans["S00.uv.v"]
    _write_channels(tmp_path / "m.exr", chans)
    with pytest.raises(jaxrtg.InputError, match=r"missing G-buffer channels \['S00.uv.v', 'S01.N.x'\]"):
        read_gbuffer(tmp_path / "m.exr")


def test_mismatched_sample_counts(tmp_path):
    _write_channels(tmp_path / "c.exr", _full(2), offsets="0.5 0.5")
    with pytest.raises(jaxrtg.InputError, match="mismatched sample counts: channels hold 2 samples per pixel, "
                                                 "'jaxrtg:sample_offsets' has 1"):
        read_gbuffer(tmp_path / "c.exr")


def test_missing_offsets_and_files(tmp_path):
    _write_channels(tmp_path / "o.exr", _full(2), offsets=None)
    with pytest.raises(jaxrtg.InputError, match="missing header attribute 'jaxrtg:sample_offsets'"):
        read_gbuffer(tmp_path / "o.exr")
    with pytest.raises(jaxrtg.InputError, match="G-buffer file not found"):
        read_gbuffer(tmp_path / "nothing.exr")
    _write_channels(tmp_path / "r.exr", {"R": np.zeros((2, 2)), "G": np.zeros((2, 2))})
    with pytest.raises(jaxrtg.InputError, match="no per-sample channels"):
        read_gbuffer(tmp_path / "r.exr")


def test_write_rejects_malformed_gbuffer(g16, tmp_path):
    import dataclasses

    bad = dataclasses.replace(g16, depth=np.asarray(g16.depth)[:, :, :2])
    with pytest.raises(jaxrtg.InputError, match="mismatched sample counts: G-buffer depth has 2 samples"):
        write_gbuffer(tmp_path / "b.exr", bad)
