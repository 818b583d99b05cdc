"""The gather's VPL axis sharded over 4 forced CPU devices equals one device."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = r"""
import numpy as np, jax
import jaxrtg.gi as gi
assert len(jax.devices()) == 4, jax.devices()
scene = gi.gi_cornell_box(width=16, height=16)
s = gi.surfels(scene, 512, seed=0)
vpls = gi.sample_vpls(gi.reflective_shadow_maps(scene, resolution=16), 100, seed=0)
tree = gi.surfel_tree(gi.surfels(scene, 2048, seed=1))
m = gi.ism(tree, vpls, 16)
one = np.asarray(gi.gather(s.position, s.normal, s.albedo, vpls, data=m.depth, clamp=10.0,
                           resolution=16))
four = gi.gather(s.position, s.normal, s.albedo, vpls, data=m.depth, clamp=10.0,
                 resolution=16, devices=jax.devices())
assert len(four.sharding.device_set) == 4
np.testing.assert_allclose(np.asarray(four), one, rtol=1e-5, atol=1e-9)
print("ok", float(one.mean()))
"""


def test_gather_on_four_devices_equals_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[2], timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.startswith("ok") and float(out.stdout.split()[1]) > 0
