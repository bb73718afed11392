"""A small schema checker for the project's YAML files (profiles, scenarios).

Every error names the file, the field (dotted path) and what is allowed, so a person can fix
the file from the message alone. Unknown keys are errors: typos never pass silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A file that cannot be used, with a message that says where and why."""


@dataclass(frozen=True)
class Num:
    """A number in [low, high]; ``why`` explains a limit that is not obvious."""

    low: float | None = None
    high: float | None = None
    integer: bool = False
    why: str = ""


@dataclass(frozen=True)
class Choice:
    values: tuple[str, ...]


@dataclass(frozen=True)
class Vec:
    """A list of ``n`` numbers, each in [low, high]."""

    n: int
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class Opt:
    """An optional field with a default."""

    spec: Any
    default: Any = None


Schema = dict[str, Any]  # field -> Num | Choice | Vec | type | Schema | Opt | ListOf | callable


@dataclass(frozen=True)
class ListOf:
    item: Any
    min_len: int = 0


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


def check(value: Any, spec: Any, where: str, origin: str) -> Any:
    """Validate ``value`` against ``spec``; return it with defaults filled in."""

    def fail(msg: str) -> ConfigError:
        return ConfigError(f"{origin}: {where or 'top level'}: {msg}")

    if isinstance(spec, Opt):
        return spec.default if value is None else check(value, spec.spec, where, origin)
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            raise fail(f"expected a mapping with keys {', '.join(spec)}, got {_kind(value)}")
        unknown = [k for k in value if k not in spec]
        if unknown:
            raise fail(f"unknown key {unknown[0]!r} (allowed: {', '.join(spec)})")
        out = {}
        for key, sub in spec.items():
            path = f"{where}.{key}" if where else str(key)
            if key not in value and not isinstance(sub, Opt):
                raise ConfigError(f"{origin}: {path}: missing (required)")
            out[key] = check(value.get(key), sub, path, origin)
        return out
    if isinstance(spec, ListOf):
        if not isinstance(value, list):
            raise fail(f"expected a list, got {_kind(value)}")
        if len(value) < spec.min_len:
            raise fail(f"expected at least {spec.min_len} entries, got {len(value)}")
        return [check(v, spec.item, f"{where}[{i}]", origin) for i, v in enumerate(value)]
    if isinstance(spec, Num):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(f"expected a number, got {_kind(value)}")
        if spec.integer and not float(value).is_integer():
            raise fail(f"expected a whole number, got {value}")
        if spec.low is not None and value < spec.low:
            raise fail(f"{value} is below the minimum {spec.low}{_why(spec)}")
        if spec.high is not None and value > spec.high:
            raise fail(f"{value} is above the maximum {spec.high}{_why(spec)}")
        return int(value) if spec.integer else float(value)
    if isinstance(spec, Choice):
        if value not in spec.values:
            raise fail(f"{value!r} is not one of {', '.join(spec.values)}")
        return value
    if isinstance(spec, Vec):
        if not isinstance(value, list) or len(value) != spec.n:
            raise fail(f"expected a list of {spec.n} numbers, got {value!r}")
        return [check(v, Num(spec.low, spec.high), f"{where}[{i}]", origin)
                for i, v in enumerate(value)]
    if spec is bool:
        if not isinstance(value, bool):
            raise fail(f"expected true or false, got {value!r}")
        return value
    if spec is str:
        if not isinstance(value, str) or not value.strip():
            raise fail(f"expected text, got {_kind(value)}")
        return value
    if callable(spec):  # a custom check: returns the value or raises ValueError
        try:
            return spec(value)
        except (ValueError, TypeError) as exc:
            raise fail(str(exc)) from None
    raise TypeError(f"bad schema at {where}: {spec!r}")


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    return {dict: "a mapping", list: "a list", str: f"text {value!r}"}.get(type(value),
                                                                          repr(value))


def _why(spec: Num) -> str:
    return f" ({spec.why})" if spec.why else ""

