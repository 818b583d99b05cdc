"""The ``jaxrtg`` command.

Subcommands live one per module in ``jaxrtg/commands/``; each module defines ``register(sub)``
which adds its parser and sets ``func``. Modules are discovered, so a room adds a command by
adding a file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from jaxrtg.errors import InputError


class HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default, unless its help already speaks of it or there is none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (action.option_strings and action.nargs != 0 and "default" not in text.lower()
                and action.default not in (None, False, argparse.SUPPRESS)):
            text += " (default: %(default)s)"
        return text


class _Commands:
    """What ``register(sub)`` receives: ``add_parser`` gives every subcommand its help line as
    description and the defaults-showing :class:`HelpFormatter`."""

    def __init__(self, sub):
        self._sub = sub

    def add_parser(self, name: str, **kwargs) -> argparse.ArgumentParser:
        kwargs.setdefault("description", kwargs.get("help"))
        kwargs.setdefault("formatter_class", HelpFormatter)
        return self._sub.add_parser(name, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    import jaxrtg.commands as commands

    parser = argparse.ArgumentParser(
        prog="jaxrtg",
        description="Real-time geometry synthesis in JAX: subdivision with basis function tables, "
                    "ManyLoDs cuts, adaptive deferred anti-aliasing.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"jaxrtg.commands.{info.name}")
        module.register(_Commands(sub))
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``jaxrtg`` with ``argv``; returns the exit status (2 for bad input or arguments).

    Usage errors are reported by the subcommand's own parser (its usage line, not the top
    level's). Bad input (:class:`~jaxrtg.InputError`) and failed reads or writes (``OSError``)
    print one line, no traceback."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        sub = _subparser(parser, args.command)
        (sub or parser).error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (InputError, OSError) as e:
        print(f"jaxrtg {args.command}: error: {e}", file=sys.stderr)
        return 2


def _subparser(parser: argparse.ArgumentParser, command: str | None):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(command)
    return None


if __name__ == "__main__":
    sys.exit(main())
