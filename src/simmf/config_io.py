"""Typed configuration from plain YAML data, shared by the model and training configs.

:func:`build_dataclass` builds a (nested) dataclass from a mapping, converting values to the annotated
types and raising :class:`ConfigError` that names the dotted field for unknown keys or wrong types;
:func:`expand_dotted` turns ``{"a.b": 1}`` overrides into nested mappings.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type or out of range; the message names the field."""


def to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [to_plain(v) for v in obj]
    return obj


def convert(tp: Any, value: Any, path: str, what: str = "config") -> Any:
    """Convert a plain YAML value to the annotated type ``tp`` (dataclasses, tuples, dicts, unions, scalars)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{what} field '{path}': expected a mapping, got {type(value).__name__}")
        return build_dataclass(tp, value, path, what)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{what} field '{path}': expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, f"{path}[{i}]", what) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{what} field '{path}': expected {len(args)} values, got {len(value)}")
        return tuple(convert(a, v, f"{path}[{i}]", what) for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{what} field '{path}': expected a mapping, got {value!r}")
        return {str(k): convert(args[1], v, f"{path}.{k}", what) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return convert(inner[0], value, path, what)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{what} field '{path}': expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{what} field '{path}': expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{what} field '{path}': expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{what} field '{path}': expected a string, got {value!r}")
        return value
    return value


def build_dataclass(cls: type[T], data: Mapping[str, Any], path: str = "", what: str = "config") -> T:
    """Construct dataclass ``cls`` from a mapping; unknown keys and wrong types raise :class:`ConfigError`."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        where = path or "<root>"
        raise ConfigError(f"{what} field '{where}': unknown key(s) {unknown}; known {sorted(names)}")
    kwargs = {k: convert(hints[k], v, f"{path}.{k}" if path else k, what) for k, v in data.items()}
    return cls(**kwargs)


def expand_dotted(overrides: Mapping[str, Any], what: str = "config") -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}`` (nested values expanded too)."""
    out: dict[str, Any] = {}
    for k, v in overrides.items():
        parts = str(k).split(".")
        cur = out
        for p in parts[:-1]:
            cur = cur.setdefault(p, {})
            if not isinstance(cur, dict):
                raise ConfigError(f"{what} override '{k}': '{p}' is not a section")
        val = expand_dotted(v, what) if isinstance(v, Mapping) else v
        if isinstance(val, dict) and isinstance(cur.get(parts[-1]), dict):
            deep_update(cur[parts[-1]], val)
        else:
            cur[parts[-1]] = val
    return out


def deep_update(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
    """Recursively merge ``src`` into ``dst`` (mappings merged key by key, everything else replaced)."""
    for k, v in src.items():
        if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
            deep_update(dst[k], v)
        else:
            dst[k] = v


