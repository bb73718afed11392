"""JSON Schemas of the project's YAML files, generated from their models: ``profile``
(``hardware.profile.ProfileFile``) and ``scenario`` (``app.scenario.ScenarioFile``). Editors
use them to complete and check the files (see the README); ``schemas/*.schema.json`` are the
committed copies, rewritten by ``python -m app.schemas`` (a test checks they are current)."""

from __future__ import annotations

import json
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parents[1] / "schemas"
KINDS = ("profile", "scenario")


def json_schema(kind: str) -> dict:
    if kind == "profile":
        from hardware.profile import ProfileFile as model
    elif kind == "scenario":
        from app.scenario import ScenarioFile as model
    else:
        raise ValueError(f"unknown schema {kind!r} (allowed: {', '.join(KINDS)})")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **model.model_json_schema()}


def schema_text(kind: str) -> str:
    """The schema as committed: indented JSON, one trailing newline."""
    return json.dumps(json_schema(kind), indent=2) + "\n"


def schema_path(kind: str) -> Path:
    return SCHEMA_DIR / f"{kind}.schema.json"


def main() -> None:
    for kind in KINDS:
        schema_path(kind).write_text(schema_text(kind))
        print(f"wrote {schema_path(kind)}")


if __name__ == "__main__":
    main()
