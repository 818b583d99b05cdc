"""``jaxrtg aa``: writes the image (EXR + PNG), heat map, error map and a summary; bad input -> exit 2."""

from __future__ import annotations

import json
import re

import numpy as np

from jaxrtg.cli import main
from jaxrtg.image import read


def test_cli_writes_outputs(tmp_path, capsys):
    # The room's tiny view (tests/aa/conftest.py: 12x9, 16 spp, the same 4-light grid): test_render
    # renders the very same G-buffer and lights, so the compiled programs are shared.
    rc = main(["aa", "cornell", "--method", "adaptive", "--width", "12", "--height", "9", "--spp", "16",
               "--reference-spp", "16", "--lights", "4", "--out", str(tmp_path)])
    assert rc == 0
    exr = read(tmp_path / "cornell_adaptive.exr")
    assert exr.shape == (9, 12, 3) and np.all(np.isfinite(exr))
    for suffix in ("png", "heat.png", "error.png"):
        name = f"cornell_adaptive.{suffix}" if suffix == "png" else f"cornell_adaptive_{suffix}"
        assert read(tmp_path / name).shape[:2] == (9, 12)
    summary = json.loads((tmp_path / "cornell_adaptive.json").read_text())
    assert 0 < summary["shaded_fraction"] <= 1 and summary["psnr"] > 20
    assert sum(summary["cluster_histogram"]) == 12 * 9
    # Progress: one stderr line per stage of each render, in order, ended with its seconds.
    lines = capsys.readouterr().err.splitlines()
    stages = [re.fullmatch(r"(.+): (\w+) \.\.\. (\d+\.\d\d) s", line) for line in lines]
    assert all(stages), lines
    assert [m.group(1, 2) for m in stages] == (
        [("adaptive 16 spp", s) for s in ("raster", "classify", "schedule", "shade", "resolve")]
        + [("reference ssaa 16 spp", s) for s in ("raster", "shade", "resolve")]), lines
    # Each line's seconds enclose that stage's timing in the JSON (and are not a running total).
    for m in stages[:5]:
        assert float(m.group(3)) >= round(summary["timings_s"][m.group(2)], 2) - 0.01, (m.group(0), summary)
    assert sum(float(m.group(3)) for m in stages[:5]) <= sum(summary["timings_s"].values()) + 1.0


def test_cli_bad_scene(tmp_path, capsys):
    rc = main(["aa", str(tmp_path / "scene.ply"), "--out", str(tmp_path)])
    assert rc == 2
    assert "scene must be 'cornell' or an .obj file" in capsys.readouterr().err


def test_cli_help_shows_defaults_and_the_json(capsys):
    import pytest

    with pytest.raises(SystemExit) as e:
        main(["aa", "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: adaptive)" in text and "(default: 16)" in text and "(default: out/aa)" in text
    assert "<name>_<method>.json" in text


def test_cli_negative_lights_is_a_usage_error(capsys):
    import pytest

    with pytest.raises(SystemExit) as e:
        main(["aa", "--lights", "-3"])
    assert e.value.code == 2
    assert "argument --lights: must be >= 0, got -3" in capsys.readouterr().err


def test_cli_unwritable_output_folder_is_one_line_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = main(["aa", "--out", str(blocker / "sub"), "--width", "8", "--height", "6"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write to the output folder" in err and "Traceback" not in err
    assert not list(tmp_path.glob("**/*.png"))
