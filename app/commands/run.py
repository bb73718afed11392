"""``handover run``: scripted tree runs from scenario files (docs/scenario.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from app.scenario import load_scenario, scenario_files
from hardware.profile import DEFAULT_PROFILE, load_profile


def register(sub) -> None:
    p = sub.add_parser("run", help="run scenario files headless, in sim time")
    p.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or YAML path")
    p.add_argument("--scenario", required=True, help="a scenario file or a directory of them")
    p.add_argument("--seed", type=int, default=None, help="overrides the scenario's seed")
    p.add_argument("--json", action="store_true", help="JSON summary lines on stdout")
    p.add_argument("--record-dir", default="runs", help="where run records go (default runs/)")
    p.add_argument("--tree", default=None, metavar="FILE",
                   help="a tree file, BehaviorTree.CPP v4 XML (default: the product's tree)")
    p.set_defaults(func=run)


def run(args) -> int:
    from app.commands.tree import tree_file
    from app.scripted import run_scenario  # imports the tree and the simulator: not for --help

    profile = load_profile(args.profile)
    files = scenario_files(args.scenario)
    scenarios = [load_scenario(f) for f in files]  # every file validated before any run
    tree = tree_file(args.tree, "handover run")
    many = Path(args.scenario).is_dir()
    passed = 0
    for scenario in scenarios:
        progress = None if args.json else (lambda line: print(line, flush=True))
        if not args.json:
            print(f"== {scenario.name} ({scenario.path})", flush=True)
        summary = run_scenario(scenario, profile, args.seed, Path(args.record_dir), progress,
                               tree)
        passed += summary["passed"]
        if args.json:
            print(json.dumps(summary), flush=True)
        else:
            expected = "as expected" if summary["passed"] else f"expected {summary['expected']}"
            print(f"outcome: {summary['outcome']} ({expected}); {summary['sim_time_s']:.1f} s "
                  f"sim in {summary['wall_time_s']:.1f} s; record {summary['record']}")
            if summary.get("reason"):
                print(f"reason: {summary['reason']}")
    if many:
        total = {"runs": len(scenarios), "passed": passed, "failed": len(scenarios) - passed}
        print(json.dumps(total) if args.json else f"{passed}/{len(scenarios)} passed")
    sys.stdout.flush()
    return 0 if passed == len(scenarios) else 1
