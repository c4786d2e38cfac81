"""The ``iras`` command. Each subcommand is a module in :mod:`iras_drake.commands`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import iras_drake.commands as _commands
from iras_drake import __version__
from iras_drake.errors import IrasError


def _command_modules():
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{_commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="iras",
        description=(
            "Robot-assisted laparoscopic surgical training on Drake: a two-arm trainer that "
            "records an expert, learns each skill, guides a trainee and scores them. "
            "Units: SI inside; printed figures name their units."
        ),
    )
    parser.add_argument("--version", action="version", version=f"iras-drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``iras`` console script; returns the exit code.

    Exit 0 on success, 2 for input the commands cannot use (the :class:`~iras_drake.errors.IrasError`
    family, reported as one line naming file, field and value, and argparse's own usage errors);
    any other exception is a bug and propagates with its traceback (exit 1).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except IrasError as exc:  # bad input: one line; anything else is a bug and shows its traceback
        print(f"iras {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2


def _one_line(text: str, limit: int = 2000) -> str:
    """The message on one line (control characters from file contents shown escaped)."""
    text = " ".join(text.split())
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


if __name__ == "__main__":
    sys.exit(main())
