"""Experiment configs read from and written to TOML: every key's type checked against its
default's, so a typo or a wrong type fails with one sentence naming the key
(taichinav.config holds the sections and their validation)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import fields
from pathlib import Path

from .config import _SECTIONS, ConfigError, ExperimentConfig


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# the kind of element of each list key whose default is empty (the others take their
# default's: integers, numbers, strings, or points)
_LIST_ELEMENTS = {"scenarios.starts": "point", "scenarios.targets": "point",
                  "study.seeds": "integer", "study.forecast_horizons": "integer",
                  "study.fine_wakes": "string"}


def _element_kind(name: str, default: tuple) -> str | None:
    if name in _LIST_ELEMENTS:
        return _LIST_ELEMENTS[name]
    if not default:
        return None
    d0 = default[0]
    if isinstance(d0, bool):
        return None
    if isinstance(d0, int):
        return "integer"
    if isinstance(d0, float):
        return "number"
    if isinstance(d0, str):
        return "string"
    if isinstance(d0, tuple):
        return "point"
    return None


def _check_scalar(name: str, kind: str, x) -> None:
    """One value of `kind` ("integer", "number", "string"), or a sentence naming it."""
    if kind == "integer":
        if isinstance(x, bool) or not isinstance(x, int):
            raise ConfigError(f"{name} must be an integer, got {x!r}")
    elif kind == "number":
        if not _is_number(x):
            raise ConfigError(f"{name} must be a number, got {x!r}")
        if isinstance(x, float) and not math.isfinite(x):
            raise ConfigError(f"{name} must be a finite number, got {x!r}")
    elif kind == "string":
        if not isinstance(x, str):
            raise ConfigError(f"{name} must be a string, got {x!r}")


def _check_elements(name: str, v, default: tuple) -> None:
    """The elements of a list key have the kind of its default's (integers, numbers,
    strings, or points of 2 or 3 numbers, all of one length), so a typo fails here naming
    the key and the element (scenarios.targets[0][0]), not deep in a run."""
    kind = _element_kind(name, default)
    if kind is None:
        return
    if kind != "point":
        for i, x in enumerate(v):
            _check_scalar(f"{name}[{i}]", kind, x)
        return
    for i, x in enumerate(v):
        if not isinstance(x, (list, tuple)):
            raise ConfigError(f"{name}[{i}] must be a point [x, y] or [x, y, z], got {x!r}")
        if len(x) not in (2, 3):
            raise ConfigError(f"{name}[{i}] must be a point [x, y] or [x, y, z], got "
                              f"{len(x)} components")
        for j, c in enumerate(x):
            _check_scalar(f"{name}[{i}][{j}]", "number", c)
        if len(x) != len(v[0]):
            raise ConfigError(f"{name}[{i}] has {len(x)} components but {name}[0] has "
                              f"{len(v[0])}; give every point the same number")


def _coerce_section(sec: str, cls, raw: dict) -> dict:
    names = {f.name: f for f in fields(cls)}
    out = {}
    for k, v in raw.items():
        if k not in names:
            raise ConfigError(f"unknown key '{sec}.{k}' (known: {', '.join(names)})")
        default = names[k].default
        if isinstance(default, tuple):
            if not isinstance(v, (list, tuple)):
                raise ConfigError(f"{sec}.{k} must be a list, got {v!r}")
            _check_elements(f"{sec}.{k}", v, default)
            v = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        elif isinstance(default, bool):
            if not isinstance(v, bool):
                raise ConfigError(f"{sec}.{k} must be true or false, got {v!r}")
        elif isinstance(default, int):
            _check_scalar(f"{sec}.{k}", "integer", v)
        elif isinstance(default, float):
            _check_scalar(f"{sec}.{k}", "number", v)
            v = float(v)
        elif isinstance(default, str):
            _check_scalar(f"{sec}.{k}", "string", v)
        out[k] = v
    return out


def from_dict(raw: dict, base: ExperimentConfig | None = None) -> ExperimentConfig:
    """Build (and validate) a config from a nested dict such as parsed TOML."""
    base = base or ExperimentConfig()
    kw = {}
    for key, value in raw.items():
        if key == "name":
            _check_scalar("name", "string", value)
            kw["name"] = value
            continue
        if key not in _SECTIONS:
            raise ConfigError(f"unknown section [{key}] (known: name, {', '.join(_SECTIONS)})")
        if not isinstance(value, dict):
            raise ConfigError(f"[{key}] must be a table")
        kw[key] = dataclasses.replace(getattr(base, key),
                                      **_coerce_section(key, _SECTIONS[key], value))
    return dataclasses.replace(base, **kw).validate()


def load(path: str | Path) -> ExperimentConfig:
    """Read an experiment TOML file."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such config file")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    try:
        cfg = from_dict(raw)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    if "name" not in raw:
        cfg = dataclasses.replace(cfg, name=path.stem)
    return cfg


def loads(text: str) -> ExperimentConfig:
    return from_dict(tomllib.loads(text))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not (isinstance(v, float) and v != v) else "nan"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def dump_toml(d: dict) -> str:
    """Write a two-level dict (name + sections) as TOML text."""
    lines = []
    for k, v in d.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            for kk, vv in v.items():
                lines.append(f"{kk} = {_toml_value(vv)}")
    return "\n".join(lines) + "\n"
