"""Reading the settings: a project file's TOML into the frozen sections of
:mod:`mmsqa.project.settings`, strictly (an unknown key, a wrong type or a bad value is an error
that names the file, the section and the valid keys), and back into a mapping."""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError
from ..qa.settings import SeparationConfig
from .settings import ProjectConfig

__all__ = ["from_mapping", "load_project", "read_toml", "to_mapping"]


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if dataclasses.is_dataclass(tp):
        return "table"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, where: str, source: Path | str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _convert(value, args[0], where, source)
        for arg in args:  # the first that takes the value (e.g. bool | Literal["auto"])
            try:
                return _convert(value, arg, where, source)
            except ConfigError:
                continue
        raise ConfigError(source, f"{where} = {value!r} is not allowed", f"Use {_type_name(tp)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(source, f"{where} must be a table, not {type(value).__name__}")
        return from_mapping(tp, value, source, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(source, f"{where} must be a list, not {value!r}")
        item = typing.get_args(tp)[0]
        return tuple(_convert(v, item, f"{where}[{i}]", source) for i, v in enumerate(value))
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(
                source,
                f"{where} = {value!r} is not allowed",
                f"Use one of {', '.join(map(repr, allowed))}",
            )
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, f"{where} must be a number, not {value!r}")
        if value != value:  # NaN
            raise ConfigError(source, f"{where} is NaN", "Give a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, f"{where} must be a whole number, not {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, f"{where} must be true or false, not {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, f"{where} must be a string, not {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r}")  # a programming error, not a user's


def from_mapping(cls: type, data: dict[str, Any], source: Path | str, where: str = "") -> Any:
    """Build dataclass ``cls`` from a TOML table, refusing unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        section = f"[{where}]" if where else "the top level"
        raise ConfigError(
            source,
            f"unknown key {unknown[0]!r} in {section}",
            f"Valid keys there: {', '.join(sorted(fields))}",
        )
    kwargs = {}
    for name, f in fields.items():
        key = f"{where}.{name}" if where else name
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], key, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(
                source, f"missing required key {key!r}", f"Add {key} ({f.metadata.get('doc', '')})"
            )
    return cls(**kwargs)


def to_mapping(obj: Any) -> Any:
    """Dataclass -> plain dict/list values (for writing the effective config)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_mapping(v) for v in obj]
    return obj


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file with a message that names the file and the position of a syntax error."""
    if not path.is_file():
        raise ConfigError(path, "the file does not exist")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(
            path, f"is not valid TOML ({exc})", "Fix the syntax at that line"
        ) from None


def load_project(path: str | Path) -> ProjectConfig:
    """Load and validate a project file (``project.toml``)."""
    path = Path(path)
    cfg = from_mapping(ProjectConfig, read_toml(path), path)
    if not cfg.sensors:
        raise ConfigError(path, "no [[sensors]] are given", "Add a [[sensors]] table per scanner")
    names = [s.name for s in cfg.sensors]
    if len(set(names)) != len(names):
        raise ConfigError(
            path, f"sensor names repeat: {names}", "Give each [[sensors]] its own name"
        )
    for sensor in cfg.sensors:
        if sensor.channel is not None and not 0 <= sensor.channel <= 3:
            raise ConfigError(
                path,
                f"sensor {sensor.name}: channel {sensor.channel} is no LAS scanner channel",
                "A LAS 1.4 scanner_channel is 0, 1, 2 or 3",
            )
    seg = cfg.segment
    for key in (
        "laser_gap",
        "rms_jump",
        "min_duration",
        "shortest",
        "max_duration",
        "poor_max_duration",
        "control_radius",
    ):
        if getattr(seg, key) <= 0:
            raise ConfigError(path, f"segment.{key} must be positive, not {getattr(seg, key)}")
    if seg.max_duration < 2 * seg.min_duration:
        raise ConfigError(
            path,
            f"segment.max_duration ({seg.max_duration} s) must be at least twice "
            f"segment.min_duration ({seg.min_duration} s)",
            "Raise max_duration or lower min_duration, so that a long segment can be split into"
            " parts no shorter than the minimum",
        )
    if seg.poor_max_duration < 2 * seg.shortest:
        raise ConfigError(
            path,
            f"segment.poor_max_duration ({seg.poor_max_duration} s) must be at least twice "
            f"segment.shortest ({seg.shortest} s)",
            "Raise poor_max_duration or lower shortest, so that poor-GNSS segments can be split"
            " into parts no shorter than the shortest",
        )
    _check_separation(cfg.separation, path)
    return cfg


def _check_separation(sep: SeparationConfig, path: Path) -> None:
    for key in ("cell", "max_rms"):
        if getattr(sep, key) <= 0:
            raise ConfigError(path, f"separation.{key} must be positive, not {getattr(sep, key)}")
    if sep.min_points < 3:
        raise ConfigError(
            path, f"separation.min_points must be at least 3 (a plane), not {sep.min_points}"
        )
    for key, top in (("max_angle", 90.0), ("ground_angle", 45.0)):
        if not 0 < getattr(sep, key) < top:
            raise ConfigError(
                path,
                f"separation.{key} must lie between 0 and {top:g} deg, not {getattr(sep, key)}",
            )
    bands = list(sep.bands)
    if not bands or any(b <= 0 for b in bands) or bands != sorted(set(bands)):
        raise ConfigError(
            path,
            f"separation.bands must be positive and ascending, not {bands}",
            "e.g. bands = [0.01, 0.02, 0.03] (metres), or [0.08, 0.16] for the USGS bands",
        )
