"""``handover parse TEXT [--objects "red cup, blue ball"] [--json]``: the dialogue parser on one
utterance: what was asked for, and with --objects which of the objects it means."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

from app.errors import BadInput
from behaviors.dialogue.resolve import describe, resolve
from language.parse import parse, parse_objects


@dataclass(frozen=True)
class _Obj:
    kind: str | None
    color: str | None


def objects_arg(spec: str | None) -> list[_Obj] | None:
    """``--objects`` → table objects ("-" or "" → an empty table); None when not given, i.e. no
    table to resolve against. A malformed list is BadInput."""
    if spec is None:
        return None
    try:
        return [_Obj(k, c) for k, c in parse_objects(spec)]
    except ValueError as exc:
        raise BadInput(f"--objects: {exc}") from None


def understand(text: str, objects: list[_Obj] | None) -> dict:
    """The CLI's JSON for one utterance: intent, kind, color; against a table also target (an
    index into ``objects``), object (that one's kind and color) and clarify (the question or
    reply the robot would say). Without a table (None) those three are null."""
    p = parse(text, kinds=[o.kind for o in objects or () if o.kind])
    res = resolve(p, objects) if objects is not None else None
    target = res.target if res else None
    obj = objects[target] if target is not None else None
    return {"intent": p.intent, "kind": p.kind, "color": p.color, "target": target,
            "object": {"kind": obj.kind, "color": obj.color} if obj else None,
            "clarify": res.clarify if res else None}


def print_result(result: dict, as_json: bool, table: bool) -> None:
    """One JSON object, or a line per key ("-" for none) with the target named beside its
    index; without a table (``table`` false) the target line says that none was given."""
    if as_json:
        print(json.dumps(result))
        return
    for key, value in result.items():
        if key == "object":
            continue  # on the target line
        if key == "target" and value is not None:
            value = f"{value} ({describe(_Obj(**result['object']))})"
        elif key == "target" and not table:
            value = "- (no table given: --objects lists what is on it)"
        print(f"{key}: {'-' if value is None else value}")


def run(args: argparse.Namespace) -> int:
    objects = objects_arg(args.objects)
    print_result(understand(args.text, objects), args.json, objects is not None)
    return 0


def register(subparsers) -> None:
    description = (__doc__ or "").split(":", 1)[-1].strip().replace("``", "")
    p = subparsers.add_parser("parse", help="parse one utterance into intent and slots",
                              description=description)
    p.add_argument("text", help="the utterance, e.g. 'bring me the red cup'")
    add_table_and_json_options(p)
    p.set_defaults(func=run)


def add_table_and_json_options(p) -> None:
    """``--objects`` and ``--json``, as parse and transcribe take them."""
    p.add_argument("--objects", default=None,
                   help="objects on the table, 'red cup, blue ball' ('-' for none), to resolve "
                        "the request against; without it the utterance is parsed alone")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
