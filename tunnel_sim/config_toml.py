"""The typed configuration in and out of TOML: read a file (hostile until checked), build, write back.

:func:`load_config` reads a TOML file (bounded size, UTF-8, parse errors, deep nesting and huge numbers
become one :class:`~tunnel_sim.config.ConfigError` naming the file); :func:`config_from_dict` builds a
:class:`~tunnel_sim.config.SimConfig` from nested tables, rejecting unknown keys and wrong types with the
dotted key; :func:`dump_toml` writes a configuration that :func:`load_config` reads back to an equal object.
The sections themselves and their range checks are :mod:`tunnel_sim.config`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from tunnel_sim.config import ConfigError, SimConfig, clip_text, short_repr

__all__ = [
    "load_config",
    "config_from_dict",
    "config_to_dict",
    "dump_toml",
    "MAX_CONFIG_BYTES",
    "read_toml",
    "dataclass_from_dict",
]


def dataclass_from_dict(cls: type, data: Mapping[str, Any], prefix: str) -> Any:
    """Build dataclass ``cls`` from a mapping, recursing into nested dataclass fields."""
    if not isinstance(data, Mapping):
        raise ConfigError(prefix or "<root>", f"expected a table, got {type(data).__name__}")
    known = {f.name: f for f in fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in known:
            raise ConfigError(dotted, f"unknown key (allowed: {', '.join(sorted(known))})")
        f = known[key]
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default  # type: ignore[misc]
        if dataclasses.is_dataclass(default):
            kwargs[key] = dataclass_from_dict(type(default), value, dotted)
            continue
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(dotted, f"expected true or false, got {short_repr(value)}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(dotted, f"expected an integer, got {short_repr(value)}")
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(dotted, f"expected a number, got {short_repr(value)}")
            try:
                value = float(value)
            except OverflowError:
                raise ConfigError(dotted, f"{short_repr(value)} is beyond the floating-point range") from None
            if not math.isfinite(value):  # TOML has inf and nan literals; no setting of the rig may be either
                raise ConfigError(dotted, f"must be finite, got {short_repr(value)}")
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise ConfigError(dotted, f"expected a string, got {short_repr(value)}")
        kwargs[key] = value
    return cls(**kwargs)


def config_from_dict(data: Mapping[str, Any]) -> SimConfig:
    """Build a :class:`SimConfig` from nested mappings (TOML tables), defaults for what is absent.

    Raises
    ------
    ConfigError
        On an unknown key, a wrong type or an out-of-range value; the message names the dotted key.
    """
    return dataclass_from_dict(SimConfig, data, "")


def load_config(path: str | Path | None = None) -> SimConfig:
    """Load a configuration from a TOML file; ``None`` gives the paper's defaults, ``"-"`` reads standard input.

    Raises
    ------
    ConfigError
        If the file cannot be parsed or holds an invalid value.
    """
    if path is None:
        return SimConfig()
    return config_from_dict(read_toml(path))


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file read as hostile input (``"-"``: standard input), at most MAX_CONFIG_BYTES.

    Shared by every configuration file the product reads (the simulation's, the clearance plan's).

    Raises
    ------
    ConfigError
        If the file cannot be read, is too large, is not UTF-8 or is not TOML; the message names the file.
    """
    if str(path) == "-":
        import sys

        raw = sys.stdin.buffer.read(MAX_CONFIG_BYTES + 1)
        path = Path("<stdin>")
    else:
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ConfigError(str(path), f"cannot read configuration file: {exc.strerror}") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(str(path), f"configuration file is {len(raw)} bytes; at most {MAX_CONFIG_BYTES} are read")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), f"not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start}); "
                                     "TOML files are UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"malformed TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(str(path), "malformed TOML: arrays or inline tables nested too deeply to parse") from None
    except ValueError as exc:  # an integer of more than sys.get_int_max_str_digits() digits
        raise ConfigError(str(path), f"malformed TOML: a number cannot be read ({clip_text(str(exc), 120)})") from None
    return data


MAX_CONFIG_BYTES = 1 << 20
"""Largest configuration file read, bytes (the full dump of every key is about 3 kB)."""


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Nested plain-dict form of a configuration (or of one section)."""
    return dataclasses.asdict(cfg)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {value!r} as TOML")


def dump_toml(cfg: Any) -> str:
    """Write a configuration as TOML text that :func:`load_config` reads back to an equal object."""
    lines: list[str] = []

    def emit(obj: Any, prefix: str) -> None:
        scalars = [(f.name, getattr(obj, f.name)) for f in fields(obj) if not dataclasses.is_dataclass(getattr(obj, f.name))]
        tables = [(f.name, getattr(obj, f.name)) for f in fields(obj) if dataclasses.is_dataclass(getattr(obj, f.name))]
        if prefix and scalars:
            if lines:
                lines.append("")
            lines.append(f"[{prefix}]")
        for name, value in scalars:
            lines.append(f"{name} = {_toml_value(value)}")
        for name, value in tables:
            emit(value, f"{prefix}.{name}" if prefix else name)

    emit(cfg, "")
    return "\n".join(lines) + "\n"
