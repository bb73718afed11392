"""``handover console``: the Textual operator console."""

from __future__ import annotations

import os
from pathlib import Path

from app.errors import BadInput
from hardware.profile import DEFAULT_PROFILE, load_profile


def register(sub) -> None:
    p = sub.add_parser("console", help="the operator console (Textual)")
    p.add_argument("--profile", default=DEFAULT_PROFILE, help="profile name or YAML path")
    p.add_argument("--scenario", default=None,
                   help="a scenario file: its objects and person (you type for the person)")
    p.add_argument("--seed", type=int, default=None, help="overrides the scenario's seed")
    p.add_argument("--rate", type=float, default=1.0,
                   help="sim time per wall second (default 1: real time)")
    p.add_argument("--record-dir", default="runs", help="where run records go (default runs/)")
    p.add_argument("--tree", default=None, metavar="FILE",
                   help="a tree file, BehaviorTree.CPP v4 XML (default: the product's tree)")
    p.set_defaults(func=run)


def run(args) -> int:
    profile = load_profile(args.profile)  # a bad profile: ConfigError, one line, exit 2
    scenario = None
    if args.scenario:
        from app.scenario import load_scenario

        if not Path(args.scenario).is_file():
            raise BadInput(f"{args.scenario}: no such scenario file")
        scenario = load_scenario(args.scenario)
    if not 0.1 <= args.rate <= 20:
        raise BadInput(f"--rate: expected 0.1 to 20, got {args.rate}")
    from app.commands.tree import tree_file

    tree = tree_file(args.tree, "handover console")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.console.app import HandoverConsole
    from app.console.driver import default_session_factory

    sessions = default_session_factory(rate=args.rate, record_dir=Path(args.record_dir),
                                       seed=args.seed)

    def factory(profile, scenario):  # every session (a profile switch makes one) runs that tree
        session = sessions(profile, scenario)
        session.tree_file = tree
        return session

    HandoverConsole(profile, scenario, factory, records_dir=args.record_dir).run()
    return 0
