"""The `jaxrtg` command: entry point installed, help lists every command, info prints devices."""

import subprocess
import sys

import jax

from jaxrtg.cli import build_parser, main


def test_console_entry_point_runs_help():
    exe = __import__("pathlib").Path(sys.executable).with_name("jaxrtg")
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=True).stdout
    for command in ("info", "demo", "mesh-info"):
        assert command in out


def test_info_prints_versions_and_devices(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert f"jax          {jax.__version__}" in out
    assert f"device       0: " in out and jax.default_backend() in out


def test_every_command_module_registers_a_runnable_subcommand():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) >= {"info", "demo"}
    for name, p in sub.choices.items():
        assert callable(p.get_default("func")), name


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: jaxrtg" in capsys.readouterr().out
