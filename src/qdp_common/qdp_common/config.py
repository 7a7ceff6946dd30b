"""Load the house config style into frozen dataclasses.

One YAML per node under config/, in ROS form::

    policy_node:
      ros__parameters:
        epsilon: 0.1
        camera: {width_px: 128, height_px: 128}

`load_ros_yaml` returns the (possibly nested) parameter dict; `dataclass_from_dict` builds the
component's dataclass from it, strictly: unknown keys, missing required keys and wrong types are errors
that name the file and the field. Range checks belong to the dataclass's own __post_init__; a ValueError
raised there is re-raised as ConfigError with the location prepended.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

_PARAMS_KEY = "ros__parameters"


class ConfigError(ValueError):
    """A config file or dict does not fit its dataclass; the message says where and what was expected."""


def load_ros_yaml(path: str | os.PathLike[str], node_name: str) -> dict[str, Any]:
    """Return the `node_name: ros__parameters:` mapping of the YAML file at `path` (nested keys kept)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(doc, dict) or node_name not in doc:
        found = sorted(map(str, doc)) if isinstance(doc, dict) else type(doc).__name__
        raise ConfigError(
            f"{path}: no top-level key {node_name!r} (found {found}); "
            f"expected '{node_name}: {_PARAMS_KEY}: {{...}}'"
        )
    section = doc[node_name]
    if not isinstance(section, dict) or set(section) != {_PARAMS_KEY}:
        keys = sorted(map(str, section)) if isinstance(section, dict) else type(section).__name__
        raise ConfigError(f"{path}: {node_name!r} must hold exactly one key {_PARAMS_KEY!r}, found {keys}")
    params = section[_PARAMS_KEY]
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ConfigError(f"{path}: {node_name}.{_PARAMS_KEY} must be a mapping, got {type(params).__name__}")
    return params


def dataclass_from_dict(cls: type[T], data: Mapping[str, Any], where: str) -> T:
    """Build dataclass `cls` (nested dataclass fields allowed) from `data`; `where` names the source.

    Supported field types: bool, int, float (int accepted, converted), str, Literal[...], X | None,
    tuple[X, ...] and tuple[X, Y] (from a list or tuple), nested dataclasses, Any.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"dataclass_from_dict needs a dataclass type, got {cls!r}")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__} fields, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(str(k) for k in data if k not in fields)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown} for {cls.__name__}; allowed: {sorted(fields)}")
    missing = [name for name, f in fields.items() if name not in data and _is_required(f)]
    if missing:
        raise ConfigError(f"{where}: missing required key(s) {missing} for {cls.__name__}")
    hints = typing.get_type_hints(cls)
    kwargs = {name: _convert(value, hints[name], f"{where}.{name}") for name, value in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML parameters as ROS names them: {"a": {"b": 1}} -> {"a.b": 1}."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of `flatten`: {"a.b": 1} -> {"a": {"b": 1}}."""
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        *groups, leaf = key.split(".")
        node = nested
        for group in groups:
            node = node.setdefault(group, {})
        node[leaf] = value
    return nested


def load_config(cls: type[T], path: str | os.PathLike[str], node_name: str) -> T:
    """`dataclass_from_dict(cls, load_ros_yaml(path, node_name))`, errors naming file and node."""
    return dataclass_from_dict(cls, load_ros_yaml(path, node_name), where=f"{path} [{node_name}]")


def _is_required(field: dataclasses.Field[Any]) -> bool:
    return field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING


def _convert(value: Any, tp: Any, where: str) -> Any:
    """Check `value` against annotation `tp`, converting int -> float and list -> tuple."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return dataclass_from_dict(tp, value, where)
    if origin is typing.Union or origin is types.UnionType:
        return _convert_union(value, args, where)
    if origin is typing.Literal:
        if any(type(value) is type(a) and value == a for a in args):
            return value
        raise ConfigError(f"{where}: {value!r} is not one of {list(args)}")
    if origin is tuple or tp is tuple:
        return _convert_tuple(value, args, where)
    if tp in (bool, int, float, str):
        return _convert_scalar(value, tp, where)
    raise TypeError(f"{where}: field type {tp!r} is not supported by dataclass_from_dict")


def _convert_union(value: Any, args: tuple[Any, ...], where: str) -> Any:
    if value is None and type(None) in args:
        return None
    errors = []
    for arg in (a for a in args if a is not type(None)):
        try:
            return _convert(value, arg, where)
        except ConfigError as exc:
            errors.append(str(exc))
    raise ConfigError(f"{where}: {value!r} fits none of {[_name(a) for a in args]} ({'; '.join(errors)})")


def _convert_tuple(value: Any, args: tuple[Any, ...], where: str) -> tuple[Any, ...]:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
    if not args:
        return tuple(value)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}: {list(value)!r}")
    return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))


def _convert_scalar(value: Any, tp: type, where: str) -> Any:
    # bool is a subclass of int: `true` must not pass as 1, nor 1 as `true`.
    ok = type(value) is tp or (tp is float and type(value) is int)
    if not ok:
        raise ConfigError(f"{where}: expected {tp.__name__}, got {type(value).__name__} {value!r}")
    return float(value) if tp is float else value


def _name(tp: Any) -> str:
    return getattr(tp, "__name__", repr(tp))
