"""What the project's YAML files (profiles, scenarios) are checked with: pydantic models built
on ``Config``, and ``validate``, which turns pydantic's first error into one ``ConfigError``
line naming the file, the field (dotted path) and what is allowed, so that a person can fix
the file from the message alone. Unknown keys are errors: typos never pass silently.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    WrapValidator,
    model_validator,
)


class ConfigError(ValueError):
    """A file that cannot be used, with a message that says where and why."""


class Problem(ValueError):
    """A validator's complaint about a field below the model it checks: ``at`` is the rest
    of the path, e.g. ``Problem("overlaps scene.objects[0]", "objects", 1)`` raised by the
    scene names ``scene.objects[1]``."""

    def __init__(self, message: str, *at: str | int) -> None:
        super().__init__(message)
        self.at = at


class Config(BaseModel):
    """A mapping in a file: strict types (no "2" for 2, no 1 for true), no unknown keys. A key
    given as null (``key:`` with nothing after it) takes its default."""

    model_config = ConfigDict(extra="forbid", strict=True, use_attribute_docstrings=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, cls):
            return data
        keys = ", ".join(cls.model_fields)
        if not isinstance(data, dict):
            raise ValueError(f"expected a mapping with keys {keys}, got {kind_of(data)}")
        unknown = [k for k in data if k not in cls.model_fields]
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r} (allowed: {keys})")
        return {k: v for k, v in data.items()
                if v is not None or cls.model_fields[k].is_required()}


def number(low: float | None = None, high: float | None = None, why: str = "",
           integer: bool = False) -> Any:
    """A number in [low, high] (a whole one with ``integer``); ``why`` explains a limit that
    is not obvious, in the message and in the JSON Schema."""
    note = f" ({why})" if why else ""

    def in_range(value: Any, handler):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if low is not None and value < low:
                raise ValueError(f"{value} is below the minimum {low}{note}")
            if high is not None and value > high:
                raise ValueError(f"{value} is above the maximum {high}{note}")
        return handler(value)

    return Annotated[int if integer else float, Field(ge=low, le=high, description=why or None),
                     WrapValidator(in_range)]


def vector(n: int, low: float | None = None, high: float | None = None) -> Any:
    """A list of ``n`` numbers, each in [low, high]."""

    def of_length(value: Any, handler):
        if not isinstance(value, list) or len(value) != n:
            raise ValueError(f"expected a list of {n} numbers, got {value!r}")
        return handler(value)

    return Annotated[list[number(low, high)], Field(min_length=n, max_length=n),
                     WrapValidator(of_length)]


def _not_blank(value: str) -> str:
    if not value.strip():
        raise ValueError(f"expected text, got {kind_of(value)}")
    return value


Text = Annotated[str, Field(min_length=1), AfterValidator(_not_blank)]


def load_yaml(path: Path) -> Any:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: invalid YAML{where}: {problem}") from None


def validate(model: Any, data: Any, origin: str | None, where: tuple[str, ...] = (),
             context: dict | None = None) -> Any:
    """``model`` (a ``Config`` class or a ``TypeAdapter``) validated from ``data``; a problem
    raises one ConfigError line "ORIGIN: FIELD: what is wrong" (the first one pydantic
    found). ``origin`` names the file (None: no file), ``where`` is the path of ``data`` in
    it; ``context`` goes to the validators (e.g. the file's folder)."""
    check = getattr(model, "model_validate", None) or model.validate_python
    try:
        return check(data, context=context)
    except ValidationError as exc:
        problem = describe(exc.errors()[0], data, where)
        raise ConfigError(f"{origin}: {problem}" if origin else problem) from None


def describe(error: dict, data: Any, where: tuple[str, ...] = ()) -> str:
    """One of pydantic's errors as "FIELD: what is wrong", FIELD dotted from the file's top."""
    parts: list[str | int] = list(where)
    node, loc = data, error["loc"]
    for i, part in enumerate(loc):
        missing_key = error["type"] == "missing" and i == len(loc) - 1
        if isinstance(node, dict) and part not in node and not missing_key:
            continue  # a union's tag (the backend a device was validated as), not a key
        parts.append(part)
        inside = isinstance(node, dict) and part in node or (
            isinstance(node, list) and isinstance(part, int) and part < len(node))
        node = node[part] if inside else None
    parts += getattr(error.get("ctx", {}).get("error"), "at", ())
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts).lstrip(".")
    return f"{path or 'top level'}: {_message(error)}"


def _message(error: dict) -> str:
    kind, value, ctx = error["type"], error["input"], error.get("ctx", {})
    if kind == "missing":
        return "missing (required)"
    if kind in ("value_error", "assertion_error"):
        return str(ctx["error"])
    if kind == "backend":  # a device's Discriminator: its message lists the backends
        if isinstance(value, dict) and "backend" in value:
            return f"unknown backend {value['backend']!r} (allowed: {error['msg']})"
        return f"expected a mapping with a backend (one of {error['msg']})"
    if kind == "int_type" and isinstance(value, float):
        return f"expected a whole number, got {value}"
    if kind in ("int_type", "float_type", "int_parsing", "float_parsing"):
        return f"expected a number, got {kind_of(value)}"
    if kind == "bool_type":
        return f"expected true or false, got {value!r}"
    if kind in ("string_type", "string_too_short"):
        return f"expected text, got {kind_of(value)}"
    if kind == "list_type":
        return f"expected a list, got {kind_of(value)}"
    if kind == "literal_error":
        choices = re.findall(r"'([^']*)'", ctx["expected"]) or [ctx["expected"]]
        return f"{value!r} is not one of {', '.join(choices)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"expected a mapping, got {kind_of(value)}"
    return error["msg"]


def kind_of(value: Any) -> str:
    if value is None:
        return "nothing"
    return {dict: "a mapping", list: "a list", str: f"text {value!r}"}.get(type(value),
                                                                          repr(value))
