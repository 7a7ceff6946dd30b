"""YAML <-> message fields without rosidl_runtime_py: ros2cli's filling (`topic pub`, `service call`,
`action send_goal`) and printing (`topic echo`), on the generated classes' own introspection
(`get_fields_and_field_types()`, `SLOT_TYPES`: rosidl_parser definitions).

Filling is stricter than rosidl_runtime_py's `set_message_fields` where that one converts silently
(`bool('false')` is True there; 1.5 becomes 1 in an int field): a value of the wrong type is an error
naming the field, the value and the type expected. `header: auto` and `stamp: now` take the time given.
"""

from __future__ import annotations

import array
import importlib
import sys
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
import yaml
from rosidl_parser import definition as idl

from qdp_ros2cli.core.ament import CliError, interfaces, split_type

INT_RANGES = {f"{sign}int{bits}": ((0, 2**bits - 1) if sign else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1))
              for sign in ("", "u") for bits in (8, 16, 32, 64)}
INT_RANGES.update({"octet": (0, 255), "char": (0, 255), "uint8": (0, 255)})
FLOATS = ("float", "double", "long double")


def interface_class(name: str, default_kind: str = "msg") -> type:
    """The generated class of 'pkg/msg/Name' ('pkg/Name' means `default_kind`); CliError if unknown."""
    package, kind, type_name = split_type(name, default_kind)
    try:
        module = importlib.import_module(f"{package}.{kind}")
    except ImportError:
        raise CliError(f"The passed type '{name}' is invalid: no Python package '{package}.{kind}' is installed "
                       f"(see `ros2 interface list`)") from None
    cls = getattr(module, type_name, None)
    if not isinstance(cls, type):
        known = [n.split("/")[-1] for n in interfaces()[kind] if n.startswith(f"{package}/")]
        raise CliError(f"The passed type '{name}' is invalid: '{package}/{kind}' has no '{type_name}' "
                       f"(known: {', '.join(known)})")
    return cls


def type_name(cls_or_msg: Any) -> str:
    """'pkg/msg/Name' of a generated class or instance."""
    cls = cls_or_msg if isinstance(cls_or_msg, type) else type(cls_or_msg)
    package, kind = cls.__module__.split(".")[:2]
    return f"{package}/{kind}/{cls.__name__}"


def _slots(msg: Any) -> dict[str, Any]:
    return dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))


def parse_yaml(text: str) -> dict:
    """The YAML mapping of `text`; CliError if it is not YAML or not a mapping."""
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise CliError(f"The passed value is not valid YAML ({first}): {text!r}") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise CliError(f"The passed value needs to be a dictionary in YAML format, got {type(values).__name__} "
                       f"{text!r} (e.g. \"{{data: 1}}\")")
    return values


def _basic(value: Any, typename: str, where: str) -> Any:
    """`value` checked and converted for a field of rosidl basic type `typename`."""
    if typename == "boolean":
        if isinstance(value, bool):
            return value
        expected = "a boolean (true / false)"
    elif typename in FLOATS:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        expected = "a number"
    elif typename in INT_RANGES:
        low, high = INT_RANGES[typename]
        if isinstance(value, int) and not isinstance(value, bool):
            if low <= value <= high:
                return value
            raise CliError(f"Field '{where}' ({typename}): {value} is out of range [{low}, {high}]")
        expected = f"an integer in [{low}, {high}]"
    else:
        return value
    raise CliError(f"Field '{where}' ({typename}): {value!r} is a {type(value).__name__}, expected {expected}")


def _string(value: Any, where: str) -> str:
    if isinstance(value, (dict, list)):
        raise CliError(f"Field '{where}' (string): {value!r} is a {type(value).__name__}, expected a string")
    return value if isinstance(value, str) else str(value)  # as ros2cli: `data: 5` fills a string with '5'


def set_fields(msg: Any, values: dict, now: Callable[[], Any], where: str = "") -> None:
    """Fill `msg` from the YAML mapping `values` (nested mappings, lists, `{}` for defaults).

    `header: auto` sets a std_msgs/Header to now() with an empty frame_id, `stamp: now` a builtin_interfaces/Time
    (and any Time field) to now(); `now()` returns a builtin_interfaces/msg/Time.
    """
    if not isinstance(values, dict):
        raise CliError(f"Field '{where or '.'}' ({type_name(msg)}): {values!r} is a {type(values).__name__}, "
                       f"expected a mapping of its fields ({', '.join(msg.get_fields_and_field_types())})")
    slots = _slots(msg)
    for name, value in values.items():
        path = f"{where}.{name}" if where else str(name)
        if name not in slots:
            raise CliError(f"{type_name(msg)} has no field '{path}' (its fields: {', '.join(slots)})")
        setattr(msg, name, _value(getattr(msg, name), slots[name], value, now, path))


def _value(current: Any, slot: Any, value: Any, now: Callable[[], Any], where: str) -> Any:
    if isinstance(slot, idl.NamespacedType):
        name = "/".join(slot.namespaced_name())
        if value == "auto" and name == "std_msgs/msg/Header":
            header = type(current)()
            header.stamp = now()
            return header
        if value == "now" and name == "builtin_interfaces/msg/Time":
            return now()
        sub = type(current)()
        set_fields(sub, value, now, where)
        return sub
    if isinstance(slot, idl.AbstractNestedType):
        return _sequence(current, slot, value, now, where)
    if isinstance(slot, (idl.AbstractString, idl.AbstractWString)):
        return _string(value, where)
    return _basic(value, slot.typename, where)


def _sequence(current: Any, slot: Any, value: Any, now: Callable[[], Any], where: str) -> Any:
    if not isinstance(value, list):
        raise CliError(f"Field '{where}': {value!r} is a {type(value).__name__}, expected a list")
    size = getattr(slot, "size", None) if isinstance(slot, idl.Array) else getattr(slot, "maximum_size", None)
    if size is not None and (len(value) > size or (isinstance(slot, idl.Array) and len(value) != size)):
        need = f"exactly {size}" if isinstance(slot, idl.Array) else f"at most {size}"
        raise CliError(f"Field '{where}': {len(value)} elements, expected {need}")
    element = slot.value_type
    items = [_value(None if not isinstance(element, idl.NamespacedType) else _element_class(slot)(),
                    element, v, now, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(current, np.ndarray):
        return np.array(items, dtype=current.dtype)
    if isinstance(current, array.array):
        return array.array(current.typecode, items)
    if isinstance(current, bytes):
        return bytes(items)
    return items


def _element_class(slot: Any) -> type:
    package, kind, name = slot.value_type.namespaced_name()
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def field_of(msg: Any, path: str) -> Any:
    """The value at the dotted `path` ('status.reason') of `msg`; CliError naming the fields there."""
    value = msg
    for i, part in enumerate(path.split(".")):
        fields = value.get_fields_and_field_types() if hasattr(value, "get_fields_and_field_types") else {}
        if part not in fields:
            walked = ".".join(path.split(".")[:i]) or type_name(msg)
            raise CliError(f"Invalid field '{path}': '{walked}' has no field '{part}' "
                           f"(its fields: {', '.join(fields) or 'none, it is a ' + type(value).__name__})")
        value = getattr(value, part)
    return value


def _type_label(t: Any) -> str:
    if isinstance(t, idl.BasicType):
        return t.typename
    if isinstance(t, idl.AbstractString):
        return "string"
    if isinstance(t, idl.AbstractWString):
        return "wstring"
    if isinstance(t, idl.NamespacedType):
        return "/".join(t.namespaced_name())
    return "unknown"


def _abbreviated(value: Any, slot: Any) -> str:
    label = _type_label(slot.value_type)
    if isinstance(slot, idl.Array):
        return f"<array type: {label}[{slot.size}]>"
    if isinstance(slot, idl.BoundedSequence):
        return f"<sequence type: {label}[{slot.maximum_size}], length: {len(value)}>"
    return f"<sequence type: {label}, length: {len(value)}>"


def to_ordered(msg: Any, truncate_length: int | None = None, no_arr: bool = False) -> OrderedDict:
    """The message as an OrderedDict in field order, printed values as ros2cli's echo prints them."""
    return OrderedDict((name, _convert(getattr(msg, name), slot, truncate_length, no_arr))
                       for name, slot in _slots(msg).items())


def _convert(value: Any, slot: Any, truncate_length: int | None, no_arr: bool) -> Any:
    if isinstance(value, bytes):
        cut = value[:truncate_length] if truncate_length is not None else value
        text = "".join(chr(c) for c in cut)
        return text + "..." if len(cut) < len(value) else text
    if isinstance(value, str):
        long = truncate_length is not None and len(value) > truncate_length
        return value[:truncate_length] + "..." if long else value
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        if no_arr and slot is not None:
            return _abbreviated(value, slot)
        cut = value[:truncate_length] if truncate_length is not None else value
        items = [_convert(v, None, truncate_length, no_arr) for v in cut]
        if len(cut) < len(value):
            items.append("...")
        return tuple(items) if isinstance(value, tuple) else items
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return to_ordered(value, truncate_length, no_arr)


class _Dumper(yaml.SafeDumper):
    """yaml.dump's output for OrderedDicts in field order (ros2cli registers the same representer)."""


_Dumper.add_representer(OrderedDict, lambda d, data: d.represent_mapping("tag:yaml.org,2002:map", data.items(),
                                                                         flow_style=None))
_Dumper.add_representer(tuple, lambda d, data: d.represent_list(data))


def to_yaml(value: Any, truncate_length: int | None = None, no_arr: bool = False, flow_style: bool = False) -> str:
    """The YAML text of a message (or a plain value) as `ros2 topic echo` prints it (before its '---')."""
    data = to_ordered(value, truncate_length, no_arr) if hasattr(value, "get_fields_and_field_types") else value
    return yaml.dump(data, Dumper=_Dumper, allow_unicode=True, width=sys.maxsize, default_flow_style=flow_style,
                     sort_keys=False)
