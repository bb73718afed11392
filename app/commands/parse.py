"""``handover parse TEXT [--objects "red cup, blue ball"] [--json]``: the dialogue parser on one
utterance, resolved against the objects given."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

from app.errors import BadInput
from behaviors.dialogue.parse import parse, parse_objects
from behaviors.dialogue.resolve import resolve


@dataclass(frozen=True)
class _Obj:
    kind: str | None
    color: str | None


def objects_arg(spec: str | None) -> list[_Obj]:
    """``--objects`` → table objects; a malformed list is BadInput."""
    try:
        return [_Obj(k, c) for k, c in parse_objects(spec or "")]
    except ValueError as exc:
        raise BadInput(f"--objects: {exc}") from None


def understand(text: str, objects: list[_Obj]) -> dict:
    """The CLI's JSON for one utterance: intent, kind, color, target, clarify."""
    p = parse(text, kinds=[o.kind for o in objects if o.kind])
    res = resolve(p, objects)
    return {"intent": p.intent, "kind": p.kind, "color": p.color, "target": res.target,
            "clarify": res.clarify}


def print_result(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
        return
    for key, value in result.items():
        print(f"{key}: {'-' if value is None else value}")


def run(args: argparse.Namespace) -> int:
    print_result(understand(args.text, objects_arg(args.objects)), args.json)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("parse", help="parse one utterance into intent and slots",
                              description=(__doc__ or "").split(":", 1)[-1].strip().replace("``", ""))
    p.add_argument("text", help="the utterance, e.g. 'bring me the red cup'")
    p.add_argument("--objects", default="", help="objects on the table: 'red cup, blue ball'")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run)
