"""``handover bench [NAME ...] [--json]``: run the benchmarks in bench/."""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import sys

from app.bench import BENCHES
from app.errors import BadInput
from hardware import netguard


def register(sub) -> None:
    p = sub.add_parser("bench", help="run benchmarks (all when no name is given)")
    p.add_argument("names", nargs="*", metavar="NAME", help=f"one of: {', '.join(BENCHES)}")
    p.add_argument("--json", action="store_true", help="one JSON object per benchmark")
    p.set_defaults(func=run)


def run(args) -> int:
    names = args.names or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        raise BadInput(f"unknown benchmark {unknown[0]!r} (known: {', '.join(BENCHES)})")
    os.environ[netguard.ENV] = "1"  # benches talk to loopback twins, never to a lab
    netguard.install_guard()
    all_met = True
    for name in names:
        # with --json, stdout carries the JSON objects only: progress lines go to stderr
        with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():
            result = importlib.import_module(BENCHES[name]).run().as_dict()
        all_met &= all(g["met"] for g in result["goals"])
        if args.json:
            print(json.dumps(result), flush=True)
        else:
            print(f"== {name} ({result['machine']})")
            for k, v in result["figures"].items():
                print(f"  {k:36s} {v}")
            for g in result["goals"]:
                mark = "met " if g["met"] else "MISS"
                print(f"  [{mark}] {g['figure']} {g['op']} {g['target']} (measured {g['value']})")
    return 0
