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
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"jaxrtg {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
