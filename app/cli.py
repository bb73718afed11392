"""The ``handover`` command. Each sub-command lives in ``app/commands/<name>.py`` with
``register(subparsers)``; bad input of any kind ends in one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import importlib
import sys

from app.errors import BadInput
from hardware.config import ConfigError
from hardware.netguard import install_guard

COMMAND_MODULES = [
    "app.commands.profiles",
    "app.commands.hw",
    "app.commands.bench",
    "app.commands.parse",
    "app.commands.transcribe",
    "app.commands.say",
    "app.commands.run",
    "app.commands.console",
    "app.commands.tree",
    "app.commands.calibrate",
    "app.commands.record",
]


DESCRIPTION = ("Hand a person the object they ask for: a behaviour-tree robot\n"
               "on MuJoCo simulation or real hardware.")  # --help keeps these line breaks
EPILOG = """\
examples:
  handover run --profile sim --scenario scenarios/delivered_red_cup.yaml
  handover console --profile sim

'handover COMMAND --help' describes a command."""


class _Parser(argparse.ArgumentParser):
    """Reports a mistake as BadInput naming the parser's command ("handover run"), for main to
    print once. A sub-command reports the arguments it does not know itself, and a missing
    sub-command comes after unknown arguments ("handover --bogus" names --bogus)."""

    def error(self, message: str) -> None:  # argparse would print usage and exit 2 itself
        raise BadInput(message, prog=self.prog)

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        if not hasattr(namespace, "func"):  # every command sets func; a group of them does not
            self.error(f"a command is required (see '{self.prog} --help')")
        return namespace, extras


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="handover", description=DESCRIPTION, epilog=EPILOG,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    install_guard()  # inert unless HANDOVER_LOOPBACK_ONLY=1 (tests, benches, CI)
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except BadInput as exc:
        print(f"{exc.prog}: {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"handover: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("handover: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
