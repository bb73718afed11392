"""The ``handover`` command. Each sub-command lives in ``app/commands/<name>.py`` with
``register(subparsers)``; bad input of any kind ends in one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import importlib
import sys

from app.errors import BadInput
from hardware.config import ConfigError

COMMAND_MODULES = [
    "app.commands.profiles",
    "app.commands.hw",
    "app.commands.bench",
    "app.commands.parse",
    "app.commands.transcribe",
    "app.commands.say",
    "app.commands.run",
    "app.commands.console",
]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would print usage and exit 2 itself
        raise BadInput(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="handover", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (BadInput, ConfigError) as exc:
        print(f"handover: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("handover: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
