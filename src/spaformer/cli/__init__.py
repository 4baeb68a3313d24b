"""The ``spaformer`` command: one entry point, one module per subcommand group.

Each module in ``COMMAND_MODULES`` defines ``register(subparsers)`` which adds its subcommands and
sets ``func`` (a callable taking the parsed ``argparse.Namespace`` and returning an exit code).
User errors (bad input files, bad arguments) are reported on one line naming the input and the
problem, with a non-zero exit code; ``--debug`` shows the traceback instead.

The modules import only the standard library (and :mod:`spaformer.cli.options`) at import time;
engine code, torch and scipy are imported inside each ``func``, so ``--help``, ``--version`` and
argument errors answer in well under a second.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import typing
from collections.abc import Sequence

from spaformer import __version__

COMMAND_MODULES = (
    "spaformer.cli.data",
    "spaformer.cli.evaluate",
    "spaformer.cli.train",
    "spaformer.cli.quickstart",
    "spaformer.cli.benchmark",
    "spaformer.cli.assemble",
    "spaformer.cli.demo",
    "spaformer.cli.weights",
)

# Exceptions that describe a problem with the user's input rather than a bug.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, KeyError, LookupError)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``spaformer CMD: error: MSG (see spaformer CMD
    --help)``, exit code 2 (argparse's default prints the whole usage first)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="spaformer",
        description="Sequential 3D part assembly: data, training, evaluation, inference and pictures.",
    )
    parser.add_argument("--version", action="version", version=f"spaformer {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    # KEY=VALUE overrides may come after options (`train CONFIG --resume train.epochs=5`).
    if extra:
        if isinstance(getattr(args, "overrides", None), list) and all(
            "=" in e and not e.startswith("-") for e in extra
        ):
            args.overrides += extra
        else:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("spaformer: interrupted", file=sys.stderr)
        return 130
    except USER_ERRORS as e:
        if args.debug:
            raise
        msg = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
        msg = " ".join(line.strip() for line in msg.splitlines() if line.strip())  # one line, always
        print(f"spaformer {args.command}: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
