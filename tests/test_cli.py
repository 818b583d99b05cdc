"""The `jaxrtg` command: entry point installed, help lists every command, info prints devices."""

import subprocess
import sys

import jax
import pytest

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
    assert "device       0: " in out and jax.default_backend() in out


def test_every_command_module_registers_a_runnable_subcommand():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) >= {"info", "demo"}
    for name, p in sub.choices.items():
        assert callable(p.get_default("func")), name


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "usage: jaxrtg" in capsys.readouterr().out


def test_unknown_option_is_reported_by_the_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["mesh-info", "--nosuch"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "usage: jaxrtg mesh-info" in err and "unrecognized arguments: --nosuch" in err


def test_demo_only_refuses_unknown_or_missing_parts(capsys):
    for argv in (["demo", "--only", "nosuch"], ["demo", "--only"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'nosuch'" in err and "'mesh'" in err


def test_subcommand_help_has_a_description_and_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    out = capsys.readouterr().out
    assert "run every capability" in out and "(default: out)" in out
    assert "mesh" in out and "raster" in out  # the part names are listed


def test_os_errors_print_one_line_not_a_traceback(monkeypatch, capsys):
    import jaxrtg.commands.info as info

    def fail(args):
        raise PermissionError(13, "Permission denied", "/proc/x")

    monkeypatch.setattr(info, "run", fail)
    assert main(["info"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "jaxrtg info: error: [Errno 13] Permission denied: '/proc/x'"
