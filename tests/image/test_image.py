import numpy as np
import pytest

from jaxrtg import InputError
from jaxrtg import image
from tests.helpers import assert_close


def test_exr_named_channels_round_trip_by_name(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 7, 6)).astype(np.float32)
    names = ["zeta", "alpha", "N.x", "N.y", "N.z", "R"]  # OpenImageIO reorders these on read
    image.write(tmp_path / "g.exr", a, channels=names)
    _, stored = image.read_channels(tmp_path / "g.exr")
    assert sorted(stored) == sorted(names) and list(stored) != names
    back = image.read(tmp_path / "g.exr", channels=names)
    assert_close(back, a, atol=0, rtol=0, name="float32 EXR")


def test_exr_half_channels_round_trip_to_half_precision(tmp_path):
    a = np.linspace(-3, 3, 2 * 3 * 2, dtype=np.float32).reshape(2, 3, 2)
    image.write(tmp_path / "h.exr", a, channels=["a", "b"], dtype="half")
    assert_close(image.read(tmp_path / "h.exr", channels=["a", "b"]), a.astype(np.float16).astype(np.float32),
                 atol=0, rtol=0)


def test_png_round_trip_quantizes_to_8_bits(tmp_path):
    a = np.random.default_rng(1).random((4, 5, 3)).astype(np.float32)
    image.write(tmp_path / "a.png", a)
    assert_close(image.read(tmp_path / "a.png"), a, atol=0.5 / 255 + 1e-6)


def test_metrics_against_their_definitions():
    rng = np.random.default_rng(2)
    ref = rng.random((32, 32, 3))
    test = np.clip(ref + rng.normal(scale=0.05, size=ref.shape), 0, 1)
    assert image.psnr(ref, ref) == float("inf")
    expected = 10 * np.log10(1.0 / np.mean((ref - test) ** 2))
    assert abs(image.psnr(ref, test) - expected) < 1e-9
    assert abs(image.ssim(ref, ref) - 1.0) < 1e-12 and image.ssim(ref, test) < 0.99
    assert image.flip(ref, ref) == 0.0
    mean, fmap = image.flip(ref, test, return_map=True)
    assert 0 < mean < 1 and fmap.shape == (32, 32) and abs(fmap.mean() - mean) < 1e-5


def test_error_map_and_colormap():
    ref = np.zeros((4, 4, 3))
    test = ref.copy()
    test[1, 2] = 1.0
    emap = image.error_map(ref, test)
    assert emap.shape == (4, 4, 3)
    bright = emap.sum(-1)
    assert np.unravel_index(np.argmax(bright), bright.shape) == (1, 2)
    assert np.allclose(emap[0, 0], image.colormap(np.zeros((1, 1)), vmax=1.0)[0, 0])


@pytest.mark.parametrize("call, match", [
    (lambda p: image.write(p / "x.png", np.zeros((2, 2, 5))), "at most 4 channels"),
    (lambda p: image.write(p / "x.exr", np.zeros((2, 2, 2)), channels=["a"]), "2 distinct names"),
    (lambda p: image.write(p / "x.exr", np.zeros((2, 2, 2)), channels=["a", "a"]), "distinct"),
    (lambda p: image.write(p / "x.exr", np.zeros((2, 2)), dtype="int"), "dtype"),
    (lambda p: image.write(p / "x.png", np.full((2, 2, 3), np.nan)), "NaN"),
    (lambda p: image.write(p / "x.exr", np.zeros(3)), "shape"),
    (lambda p: image.read(p / "missing.exr"), "not found"),
    (lambda p: image.psnr(np.zeros((2, 2)), np.zeros((3, 2))), "shape"),
    (lambda p: image.ssim(np.zeros((8, 8)), np.full((8, 8), np.nan)), "NaN"),
])
def test_bad_image_input_raises(tmp_path, call, match):
    with pytest.raises(InputError, match=match):
        call(tmp_path)


def test_missing_channel_names_what_the_file_has(tmp_path):
    image.write(tmp_path / "g.exr", np.zeros((2, 2, 2)), channels=["depth", "id"])
    with pytest.raises(InputError, match=r"missing channels \['N.x'\].*depth"):
        image.read(tmp_path / "g.exr", channels=["N.x"])
