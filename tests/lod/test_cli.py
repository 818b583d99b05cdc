"""``jaxrtg lod-cut``: statistics printed for a scene agree with the library's own cut."""

from __future__ import annotations

import re

import numpy as np

import jaxrtg.lod as lod
from jaxrtg.cli import main
from jaxrtg.lod.scenes import random_views, surfels_of


def test_lod_cut_prints_the_cut_of_the_same_views(capsys, shared_data):
    path = shared_data / "meshes" / "loop" / "bunny.off"
    assert main(["lod-cut", str(path), "--views", "4", "--surfels", "300", "--tau", "2"]) == 0
    text = capsys.readouterr().out
    pairs = int(re.search(r"cut +(\d+) \(view, node\) pairs", text).group(1))
    p, n, a, v = surfels_of(str(path), 300, seed=0)
    tree = lod.build_tree(p, n, a)
    c = lod.cut(tree, random_views(v, 4, 64, seed=0), 2.0)
    assert pairs == len(c)
    assert f"tree of {tree.num_nodes} nodes" in text
    assert re.search(rf"culled +{len(c.culled)} markers", text)
    assert np.asarray(c.count).min() >= 1


def test_lod_cut_rejects_bad_input(capsys):
    assert main(["lod-cut", "--views", "0", "--surfels", "300"]) == 2
    assert "the number of views must be >= 1" in capsys.readouterr().err
    assert main(["lod-cut", "no/such/file.obj"]) == 2
    assert "scene file not found" in capsys.readouterr().err
