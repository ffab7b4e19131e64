"""Typed loading of TOML files into the frozen config dataclasses.

A TOML table maps onto a dataclass: every key must be a field, every value must have
the field's type. Errors name the dotted key, the file and the expected type.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import sys
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from ._errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

__all__ = ["config_from_mapping", "config_to_mapping", "dumps_toml", "parse_toml", "read_toml"]

T = TypeVar("T")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, raising :class:`ConfigError` naming the file on a syntax error."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found", path=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}", path=str(path)) from None


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """Parse TOML text (e.g. a file's attachment), raising :class:`ConfigError` naming
    ``where`` on a syntax error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}", path=where) from None


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, *, key: str, path: str | None) -> Any:
    """Check ``value`` against the annotation ``tp`` and return it converted."""
    where = f"{path}: " if path else ""

    def fail() -> ConfigError:
        return ConfigError(
            f"{where}key '{key}': expected {_type_name(tp)}, got {type(value).__name__} {value!r}",
            path=path,
            key=key,
        )

    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, key=key, path=path)
            except ConfigError:
                continue
        raise fail()
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value in choices:
            return value
        raise ConfigError(
            f"{where}key '{key}': expected one of {list(choices)}, got {value!r}",
            path=path,
            key=key,
        )
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise fail()
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(
                _convert(v, args[0], key=f"{key}[{i}]", path=path) for i, v in enumerate(value)
            )
        if len(args) != len(value):
            raise ConfigError(
                f"{where}key '{key}': expected {len(args)} values ({_type_name(tp)}), "
                f"got {len(value)}",
                path=path,
                key=key,
            )
        return tuple(
            _convert(v, a, key=f"{key}[{i}]", path=path)
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise fail()
        return config_from_mapping(tp, value, path=path, prefix=key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in tp)
            raise ConfigError(
                f"{where}key '{key}': expected one of {allowed}, got {value!r}",
                path=path,
                key=key,
            ) from None
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail()
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail()
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            raise fail()
        return value
    raise ConfigError(f"{where}key '{key}': unsupported config type {tp!r}", path=path, key=key)


def config_from_mapping(
    cls: type[T], data: dict[str, Any], *, path: str | None = None, prefix: str = ""
) -> T:
    """Build the dataclass ``cls`` from a mapping, starting from its defaults.

    Parameters
    ----------
    cls : type
        A (frozen) dataclass type.
    data : dict
        Values for some or all of its fields; nested dataclasses take nested tables.
    path : str, optional
        File the values came from, quoted in error messages.
    prefix : str
        Dotted key of ``data`` inside the file, quoted in error messages.

    Raises
    ------
    ConfigError
        On an unknown key or a value of the wrong type.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    where = f"{path}: " if path else ""
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in fields:
            known = ", ".join(sorted(fields))
            close = difflib.get_close_matches(name, fields, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ConfigError(
                f"{where}unknown key '{key}' ({hint}known keys"
                f"{' in ' + prefix if prefix else ''}: {known})",
                path=path,
                key=key,
            )
        kwargs[name] = _convert(value, hints[name], key=key, path=path)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(
            f"{where}[{prefix or cls.__name__}]: {exc}", path=path, key=prefix
        ) from exc


def config_to_mapping(config: Any) -> dict[str, Any]:
    """Turn a config dataclass into plain TOML-compatible values (enums by value)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, enum.Enum):
            return value.value
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value

    result = plain(config)
    if not isinstance(result, dict):
        raise TypeError("config_to_mapping expects a dataclass instance")
    return result


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def dumps_toml(data: dict[str, Any]) -> str:
    """Write a mapping of scalars, lists and nested tables as TOML text.

    ``None`` values are left out (TOML has no null), which round-trips because the
    dataclass default of such a field is ``None``.
    """
    lines: list[str] = []

    def table(name: str, mapping: dict[str, Any]) -> None:
        scalars = {k: v for k, v in mapping.items() if not isinstance(v, dict) and v is not None}
        subtables = {k: v for k, v in mapping.items() if isinstance(v, dict)}
        if name and (scalars or not subtables):
            lines.append(f"[{name}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        if scalars:
            lines.append("")
        for k, v in subtables.items():
            table(f"{name}.{k}" if name else k, v)

    table("", data)
    return "\n".join(lines).rstrip() + "\n"
