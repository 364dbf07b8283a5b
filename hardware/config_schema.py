"""Strict YAML-to-dataclass loading: unknown, missing and out-of-range keys name file and key."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from hardware.errors import ConfigError

T = TypeVar("T")


class ConfigValueError(ValueError):
    """Raised by a config dataclass's `__post_init__`: `key` is relative to that dataclass."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(reason)
        self.key = key
        self.reason = reason


def require(condition: bool, key: str, reason: str) -> None:
    """Fail validation of `key` with `reason` unless `condition` holds."""
    if not condition:
        raise ConfigValueError(key, reason)


def read_yaml(path: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file, or a ConfigError naming the file."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read config ({exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections, got {type(data).__name__}")
    return data


def build(cls: type[T], data: Any, where: str) -> T:
    """Instantiate dataclass `cls` from `data`, checking keys and types; `where` prefixes errors."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {_kind(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(
                f"{where}: unknown key {key!r} (expected one of: {', '.join(fields)})"
            )
    values: dict[str, Any] = {}
    for name, field in fields.items():
        if name not in data:
            if (
                field.default is dataclasses.MISSING
                and field.default_factory is dataclasses.MISSING
            ):
                raise ConfigError(f"{where}.{name}: missing")
            continue
        values[name] = convert(hints[name], data[name], f"{where}.{name}")
    try:
        return cls(**values)
    except ConfigValueError as exc:
        raise ConfigError(f"{where}.{exc.key}: {exc.reason}") from None


def convert(hint: Any, value: Any, where: str) -> Any:
    """Check `value` against the type `hint` (scalars, tuples, optionals, dataclasses)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        (inner,) = [o for o in options if o is not type(None)]
        return convert(inner, value, where)
    if dataclasses.is_dataclass(hint):
        return build(hint, value, where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {_kind(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(convert(a, v, f"{where}[{i}]") for i, (a, v) in pairs)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {_kind(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise ConfigError(f"{where}: {str(value)[:12]}... is out of range") from None
        if not math.isfinite(number):
            raise ConfigError(f"{where}: must be finite")
        return number
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {_kind(value)}")
        if abs(value) > 2**31:
            raise ConfigError(f"{where}: {str(value)[:12]}... is out of range")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {_kind(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {_kind(value)}")
        return value
    if typing.get_origin(hint) is typing.Literal:
        allowed = typing.get_args(hint)
        if value not in allowed:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(map(str, allowed))}")
        return value
    raise TypeError(f"unsupported config type {hint!r} at {where}")  # a bug in a schema


def _kind(value: Any) -> str:
    return "nothing" if value is None else f"{type(value).__name__} {value!r}"[:60]
