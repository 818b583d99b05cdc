"""The gather's VPL axis sharded over 4 forced CPU devices equals one device."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = r"""
import numpy as np, jax, jax.numpy as jnp
import jaxrtg.gi as gi
assert len(jax.devices()) == 4, jax.devices()
rng = np.random.default_rng(0)
# synthetic receivers, VPLs and ISMs: the test is about the sharded sum, not their making
m, n, r = 300, 100, 16
x = rng.uniform(0, 100, (m, 3)).astype(np.float32)
nx = rng.normal(size=(m, 3)).astype(np.float32)
nx /= np.linalg.norm(nx, axis=1, keepdims=True)
a = rng.uniform(0, 1, (m, 3)).astype(np.float32)
vn = rng.normal(size=(n, 3))
vn /= np.linalg.norm(vn, axis=1, keepdims=True)
vpls = gi.VPLs(jnp.asarray(rng.uniform(0, 100, (n, 3)), jnp.float32), jnp.asarray(vn, jnp.float32),
               jnp.asarray(rng.uniform(0, 10, (n, 3)), jnp.float32))
maps = jnp.asarray(rng.uniform(20, 200, (n, r, r)), jnp.float32)
for vis, data in (("ism", maps), ("none", None)):
    one = np.asarray(gi.gather(x, nx, a, vpls, visibility=vis, data=data, clamp=5.0, resolution=r))
    four = gi.gather(x, nx, a, vpls, visibility=vis, data=data, clamp=5.0, resolution=r,
                     devices=jax.devices())
    assert len(four.sharding.device_set) == 4
    np.testing.assert_allclose(np.asarray(four), one, rtol=1e-5, atol=1e-9)
    assert one.mean() > 0
print("ok", float(one.mean()))
"""


def test_gather_on_four_devices_equals_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[2], timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.startswith("ok") and float(out.stdout.split()[1]) > 0
