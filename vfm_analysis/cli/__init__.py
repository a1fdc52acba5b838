"""The ``vfm`` command line.

Each module of this package that defines ``register(subparsers)`` adds its
subcommands; a subcommand sets ``func`` to a callable taking the parsed
arguments and returning an exit code. This module only parses, dispatches
and turns errors into one-line messages: a bad input (``ValueError``) exits
with 2 and no traceback unless ``--debug`` is given.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from .. import __version__

__all__ = ["main", "build_parser", "UsageError"]


class UsageError(ValueError):
    """A bad command-line input; reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as argparse does, but without the usage block
        self.exit(2, f"vfm: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full ``vfm`` parser with every registered subcommand."""
    parser = _Parser(prog="vfm", description="Control analysis of a vehicle-mounted flexible manipulator.")
    parser.add_argument("--version", action="version", version=f"vfm_analysis {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``vfm`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    import matplotlib

    matplotlib.use("Agg")  # the command line only writes files; never open a window
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"vfm: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("vfm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
