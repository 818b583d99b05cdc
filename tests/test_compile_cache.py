"""The opt-in persistent compilation cache: a second process reads the first one's programs."""

import os
import subprocess
import sys

import pytest

import jaxrtg
from jaxrtg import InputError

PROGRAM = """
import jax, jax.numpy as jnp
import jaxrtg
f = jax.jit(lambda x: jnp.sin(x) @ jnp.cos(x).T + x.sum())
f(jnp.ones((64, 64))).block_until_ready()
print(jax.config.jax_compilation_cache_dir)
"""


def test_environment_variable_turns_the_cache_on_in_a_new_process(tmp_path):
    env = dict(os.environ, JAXRTG_COMPILATION_CACHE=str(tmp_path / "cache"), JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", PROGRAM], env=env, capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == str((tmp_path / "cache").resolve())
    entries = list((tmp_path / "cache").iterdir())
    assert entries, "the compiled program was not written to the cache"
    # a second process finds it (no new entry for the same program)
    subprocess.run([sys.executable, "-c", PROGRAM], env=env, check=True, capture_output=True)
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == sorted(p.name for p in entries)


def test_bad_cache_folder_is_refused(tmp_path):
    file = tmp_path / "f"
    file.write_text("")
    with pytest.raises(InputError, match="exists and is not a folder"):
        jaxrtg.enable_compilation_cache(file)
