"""``jaxrtg gi``: two frames (the second through ``lod.update``) written as EXR, PNG and
stats.json, at the shapes of the session's ISM frame (conftest); bad input exits 2."""

from __future__ import annotations

import json

import numpy as np

from jaxrtg.cli import main
from jaxrtg.image import read

from tests.gi.conftest import ISM_VPLS, MAPS, R, SIZE, SPP, SURFELS


def test_cli_writes_two_frames(tmp_path):
    rc = main(["gi", "--vpls", str(ISM_VPLS), "--size", f"{SIZE}x{SIZE}", "--surfels",
               str(SURFELS), "--ism-resolution", str(R), "--spp", str(SPP),
               "--shadow-resolution", str(MAPS), "--rsm-resolution", str(MAPS), "--frames", "2",
               "--out", str(tmp_path)])
    assert rc == 0
    imgs = {k: read(tmp_path / f"{k}.exr") for k in ("direct", "indirect", "image")}
    for k, img in imgs.items():
        assert img.shape == (SIZE, SIZE, 3) and np.isfinite(img).all(), k
        assert read(tmp_path / f"{k}.png").shape[:2] == (SIZE, SIZE)
    assert imgs["indirect"].mean() > 0
    np.testing.assert_allclose(imgs["image"], imgs["direct"] + imgs["indirect"], rtol=1e-3,
                               atol=1e-6)
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert len(stats) == 2 and [s["cut_update"] for s in stats] == [False, True]
    assert all(s["vpls"] == ISM_VPLS and s["receivers"] == SIZE * SIZE * SPP for s in stats)
    assert {"cut", "ism_splat", "gather"} <= set(stats[1]["ms"])


def test_cli_bad_ism_resolution(tmp_path, capsys):
    rc = main(["gi", "--ism-resolution", "24", "--out", str(tmp_path)])
    assert rc == 2
    assert "ism_resolution must be a power of two" in capsys.readouterr().err
