"""The one ``testbed`` command. Each subcommand lives in ``testbed/commands/<name>.py``.

A command module provides ``register(subparsers)``, which adds its parser and sets
``func`` to a callable ``func(args) -> int | None`` (the exit code; None means 0).
User errors are :class:`testbed.errors.TestbedError`: printed as ``error: ...``, exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from testbed import __version__
from testbed.errors import TestbedError

#: command modules, in the order ``testbed --help`` lists them.
COMMANDS = ["model", "rms", "reproduce", "optimize", "run", "sweep", "mjcf", "consistency", "demo", "synthesize", "verify"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="testbed",
        description="Validation testbed for active suspension control of in-wheel-motor EVs.",
    )
    parser.add_argument("--version", action="version", version=f"testbed {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"testbed.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        sys.stdout = open(os.devnull, "w")
        return 0
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
