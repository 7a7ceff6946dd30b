"""Config dataclasses as ROS parameters: declared with description and range, read back strictly.

`declare_config(node, cls, prefix)` declares every field of `cls` (nested dataclasses as dotted names, as
`--params-file` writes them), with the field's docstring as description and its `bounded` range as the
parameter's range, then builds `cls` from the values the node got (defaults, YAML, command line) with the
same strict loader the training code uses (`qdp_common.config.dataclass_from_dict`).
`reject_unknown_parameters(node)` turns a YAML key that no declaration claimed into an error;
`parameters_checked(node)` does so at the point where a node has read every parameter and checked what they name,
before it does any work, and under QDP_CHECK_ONLY=1 stops the node there (`ParametersChecked`, which run_node
answers with exit code 0). Every refusal is a ConfigError naming the parameter, what it was and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from qdp_common import cli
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
                               where=f"node {node.get_name()!r} parameters{' ' + prefix[:-1] if prefix else ''}")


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
            initial: Any = ptype
        else:
            initial = list(default) if isinstance(default, tuple) else default
        try:
            param = node.declare_parameter(name, initial, descriptor)
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            given = getattr(node, "_parameter_overrides", {}).get(name)
            shown = given.value if given is not None else "?"
            raise ConfigError(f"node {node.get_name()!r} parameter {name}: "
                              f"{cli.refusal(shown, _allowed(ptype, field_range(f)))}") from exc
        value = param.value
        if value is None and default is not None:  # an empty array in YAML
            value = ()
        values[f.name] = list(value) if value is not None and not isinstance(value, (str, bool, int, float)) else value
    return values


def _allowed(ptype: Parameter.Type, bounds: tuple[float, float] | None) -> str:
    """What a parameter of ROS type `ptype` (and range `bounds`) accepts, in words."""
    kind = {Parameter.Type.BOOL: "true or false", Parameter.Type.INTEGER: "an integer",
            Parameter.Type.DOUBLE: "a number", Parameter.Type.STRING: "a string",
            Parameter.Type.INTEGER_ARRAY: "a list of integers", Parameter.Type.DOUBLE_ARRAY: "a list of numbers",
            Parameter.Type.STRING_ARRAY: "a list of strings"}.get(ptype, ptype.name)
    if bounds is None:
        return kind
    low, high = bounds
    return f"{kind} in [{low:g}, {high:g}]" if ptype in (Parameter.Type.INTEGER, Parameter.Type.DOUBLE) else \
        f"{kind}, each in [{low:g}, {high:g}]"


def reject_unknown_parameters(node: Node) -> None:
    """Raise ConfigError if the node was given parameters (YAML or command line) that nothing declared."""
    overrides = getattr(node, "_parameter_overrides", {})
    unknown = sorted(n for n in overrides if not node.has_parameter(n) and not n.startswith(_ALWAYS_ALLOWED))
    if unknown:
        declared = sorted(node._parameters)
        near = sorted({m for n in unknown for m in difflib.get_close_matches(n, declared, n=2)})
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise ConfigError(f"node {node.get_name()!r}: unknown parameter(s) {unknown}{hint}; declared: {declared}")


class ParametersChecked(Exception):
    """Raised by `parameters_checked` under QDP_CHECK_ONLY=1: the node's parameters are good, nothing more is done."""


def parameters_checked(node: Node) -> None:
    """Call where `node` has read every parameter (and checked the files they name), before it does any work:
    refuses unknown parameters (ConfigError); under QDP_CHECK_ONLY=1 raises ParametersChecked."""
    reject_unknown_parameters(node)
    if cli.check_only():
        raise ParametersChecked(node.get_name())
