"""``handover profiles``: list the profiles and whether each validates; ``--schema``: the JSON
Schema of profile files (or of scenario files) that editors check them with."""

from __future__ import annotations

import json

from hardware.config import ConfigError
from hardware.profile import DEFAULT_PROFILE, list_profiles, load_profile


def register(sub) -> None:
    p = sub.add_parser("profiles",
                       help="list hardware profiles: valid, invalid or a template to fill in")
    p.add_argument("--json", action="store_true", help="one JSON object per profile")
    p.add_argument("--schema", nargs="?", const="profile", choices=("profile", "scenario"),
                   help="print the JSON Schema of profile files (or of scenario files) instead")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.schema:
        from app.schemas import schema_text

        print(schema_text(args.schema), end="")
        return 0
    for path in list_profiles():
        try:
            profile = load_profile(str(path))
            row = {"profile": path.stem, "valid": True, "template": profile.is_template,
                   "description": profile.description,
                   "devices": {k: v["backend"] for k, v in profile.devices.items()}}
            if profile.is_template:
                row["to_fill_in"] = [where for where, _ in profile.placeholders]
        except ConfigError as exc:
            row = {"profile": path.stem, "valid": False, "error": str(exc)}
        if args.json:
            print(json.dumps(row))
        else:
            mark = ("INVALID " if not row["valid"] else
                    "template" if row["template"] else "ok      ")
            default = " (default)" if path.stem == DEFAULT_PROFILE else ""
            detail = row.get("description") or row.get("error")
            if row.get("template"):
                detail += f" (copy it and set {', '.join(row['to_fill_in'])})"
            print(f"{mark} {path.stem}{default}: {detail}")
    return 0
