"""Config dataclasses as ROS parameters: declared with description and range, read back strictly.

`declare_config(node, cls, prefix)` declares every field of `cls` (nested dataclasses as dotted names, as
`--params-file` writes them), with the field's docstring as description and its `bounded` range as the
parameter's range, then builds `cls` from the values the node got (defaults, YAML, command line) with the
same strict loader the training code uses (`qdp_common.config.dataclass_from_dict`).
`reject_unknown_parameters(node)` turns a YAML key that no declaration claimed into an error.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from qdp_common.config import ConfigError, dataclass_from_dict
from qdp_common.fields import field_docs, field_range

T = TypeVar("T")

_ALWAYS_ALLOWED = ("use_sim_time", "qos_overrides.", "start_type_description_service")


def _ros_type(tp: Any) -> Parameter.Type:
    """The ROS parameter type of a field annotation (X | None maps to X's type)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        inner = [a for a in args if a is not type(None)]
        return _ros_type(inner[0])
    if origin is typing.Literal:
        return _ros_type(type(args[0]))
    if origin is tuple:
        items = {a for a in args if a is not Ellipsis}
        if items <= {int}:
            return Parameter.Type.INTEGER_ARRAY
        if items <= {str}:
            return Parameter.Type.STRING_ARRAY
        return Parameter.Type.DOUBLE_ARRAY
    return {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER, float: Parameter.Type.DOUBLE,
            str: Parameter.Type.STRING}[tp]


def _descriptor(cls: type, f: dataclasses.Field[Any], ptype: Parameter.Type) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=field_docs(cls).get(f.name, ""))
    # Numbers may be written as 1 or 1.0 in YAML; the dataclass loader checks and converts the type.
    desc.dynamic_typing = ptype not in (Parameter.Type.BOOL, Parameter.Type.STRING)
    bounds = field_range(f)
    if bounds is not None:
        low, high = bounds
        if ptype is Parameter.Type.DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif ptype is Parameter.Type.INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            desc.additional_constraints = f"every item within [{low}, {high}]"
    else:
        desc.additional_constraints = f"checked by {cls.__name__} (see its docstring)"
    return desc


def declare_config(node: Node, cls: type[T], prefix: str = "", default: T | None = None) -> T:
    """Declare the fields of dataclass `cls` under `prefix` on `node` and return the configured instance."""
    instance = default if default is not None else cls()
    values = _declare(node, cls, instance, prefix)
    return dataclass_from_dict(cls, values,
                               where=f"node {node.get_name()!r} parameters{' ' + prefix if prefix else ''}")


def _declare(node: Node, cls: type, instance: Any, prefix: str) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        name = f"{prefix}{f.name}"
        tp = hints[f.name]
        default = getattr(instance, f.name)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            values[f.name] = _declare(node, tp, default, f"{name}.")
            continue
        ptype = _ros_type(tp)
        descriptor = _descriptor(cls, f, ptype)
        if default is None or (isinstance(default, tuple) and not default):
            descriptor.dynamic_typing = False  # rclpy: a typed, unset parameter cannot be dynamically typed
            param = node.declare_parameter(name, ptype, descriptor)
        else:
            param = node.declare_parameter(name, list(default) if isinstance(default, tuple) else default, descriptor)
        value = param.value
        if value is None and default is not None:  # an empty array in YAML
            value = ()
        values[f.name] = list(value) if value is not None and not isinstance(value, (str, bool, int, float)) else value
    return values


def reject_unknown_parameters(node: Node) -> None:
    """Raise ConfigError if the node was given parameters (YAML or command line) that nothing declared."""
    overrides = getattr(node, "_parameter_overrides", {})
    unknown = sorted(n for n in overrides if not node.has_parameter(n) and not n.startswith(_ALWAYS_ALLOWED))
    if unknown:
        declared = sorted(node._parameters)  # noqa: SLF001 - the list a user needs to fix the YAML
        raise ConfigError(f"node {node.get_name()!r}: unknown parameter(s) {unknown}; declared: {declared}")
