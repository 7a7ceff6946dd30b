"""Config dataclasses as ROS parameters: declared with description and range, read back strictly.

`declare_config(node, cls, prefix)` declares every field of `cls` (nested dataclasses as dotted names, as
`--params-file` writes them), with the field's docstring as description, its `bounded` range as the
parameter's range and its rule (qdp_common.fields) or its choices (a Literal) as additional constraints, then
builds `cls` from the values the node got (defaults, YAML, command line) with the same strict loader the training
code uses (`qdp_common.config.dataclass_from_dict`). Every parameter it declares is read-only: a
`ros2 param set` is refused ("Trying to set a read-only parameter").
`declare_live_config(node, cls, live, safe_point)` declares the same, but the fields named in `live` may be set
while the node runs: a set is checked at once by that loader (refused with its message otherwise), kept as
pending, and put in force by the node at its safe point (`LiveConfig.take()`, which logs each change).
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
from collections.abc import Callable, Collection
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from qdp_common import cli
from qdp_common.config import ConfigError, dataclass_from_dict, flatten
from qdp_common.fields import field_docs, field_range, field_rule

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


def _choices(tp: Any) -> tuple[Any, ...]:
    """The values a Literal annotation (or X | None of one) allows, else ()."""
    if typing.get_origin(tp) is typing.Literal:
        return typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return tuple(c for a in typing.get_args(tp) for c in _choices(a))
    return ()


def _descriptor(cls: type, f: dataclasses.Field[Any], tp: Any, ptype: Parameter.Type,
                live: str | None) -> ParameterDescriptor:
    """The field's description, range, rule and choices; read-only unless `live` (the safe point, in words)."""
    doc = field_docs(cls).get(f.name, "")
    desc = ParameterDescriptor(description=f"{doc} [live: a set takes effect {live}]" if live else doc,
                               read_only=live is None)
    # Numbers may be written as 1 or 1.0 in YAML; the dataclass loader checks and converts the type.
    desc.dynamic_typing = ptype not in (Parameter.Type.BOOL, Parameter.Type.STRING)
    constraints = []
    bounds = field_range(f)
    if bounds is not None:
        low, high = bounds
        if ptype is Parameter.Type.DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif ptype is Parameter.Type.INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            constraints.append(f"every item within [{low}, {high}]")
    if _choices(tp):
        constraints.append(f"one of {list(_choices(tp))}")
    if field_rule(f):
        constraints.append(field_rule(f))
    desc.additional_constraints = "; ".join(constraints)
    return desc


def declare_config(node: Node, cls: type[T], prefix: str = "", default: T | None = None) -> T:
    """Declare the fields of dataclass `cls` under `prefix` on `node`, read-only, and return the configured
    instance."""
    return _declare_config(node, cls, prefix, default, (), "")


def _declare_config(node: Node, cls: type[T], prefix: str, default: T | None, live: Collection[str],
                    safe_point: str) -> T:
    instance = default if default is not None else cls()
    values = _declare(node, cls, instance, prefix, {f"{prefix}{n}" for n in live}, safe_point)
    return dataclass_from_dict(cls, values, where=_where(node, prefix))


def _where(node: Node, prefix: str) -> str:
    return f"node {node.get_name()!r} parameters{' ' + prefix[:-1] if prefix else ''}"


def _declare(node: Node, cls: type, instance: Any, prefix: str, live: Collection[str], safe_point: str
             ) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        name = f"{prefix}{f.name}"
        tp = hints[f.name]
        default = getattr(instance, f.name)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            values[f.name] = _declare(node, tp, default, f"{name}.", live, safe_point)
            continue
        ptype = _ros_type(tp)
        descriptor = _descriptor(cls, f, tp, ptype, safe_point if name in live else None)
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
        values[f.name] = _plain(value)
    return values


def _plain(value: Any) -> Any:
    """A parameter's value as the dataclass loader takes it (arrays as lists)."""
    return list(value) if value is not None and not isinstance(value, (str, bool, int, float)) else value


def _leaf_types(cls: type, prefix: str = "") -> dict[str, Any]:
    """{dotted field name: its annotation} of the non-dataclass fields of dataclass `cls`."""
    hints, out = typing.get_type_hints(cls), {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out.update(_leaf_types(tp, f"{prefix}{f.name}."))
        elif f.init:
            out[f"{prefix}{f.name}"] = tp
    return out


def _tree(instance: Any) -> dict[str, Any]:
    """The init fields of a config dataclass as the nested dict the loader builds it from."""
    return {f.name: _tree(v) if dataclasses.is_dataclass(v := getattr(instance, f.name)) else v
            for f in dataclasses.fields(instance) if f.init}


class LiveConfig(Generic[T]):
    """A config whose live fields `ros2 param set` may change while the node runs (`declare_live_config`).

    `value` is the config in force. A set of a live parameter is checked by the YAML loader's checks (the
    dataclass's ranges and rules) and refused with their message; an accepted one waits until the node calls
    `take()` at its safe point. An integer set on a float field is set as that float (as the loader reads YAML), so
    the parameter keeps its type."""

    def __init__(self, node: Node, cls: type[T], prefix: str, value: T, live: Collection[str],
                 safe_point: str, refusal: Callable[[T], str] | None = None) -> None:
        self.value = value
        self._latest = value
        self._node, self._cls, self._prefix, self._safe_point = node, cls, prefix, safe_point
        self._refusal = refusal
        self._names = {f"{prefix}{n}" for n in live}
        _live_floats(node).update(f"{prefix}{n}" for n, tp in _leaf_types(cls).items() if n in live and tp is float)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._accept)

    def _candidate(self, params: list[Parameter]) -> T:
        tree = _tree(self._latest)
        for param in params:
            *groups, leaf = param.name[len(self._prefix):].split(".")
            branch = tree
            for group in groups:
                branch = branch[group]
            branch[leaf] = _plain(param.value)
        return dataclass_from_dict(self._cls, tree, where=_where(self._node, self._prefix))

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        mine = [p for p in params if p.name in self._names]
        why = self._refusal(self.value) if mine and self._refusal is not None else ""
        if why:
            return SetParametersResult(successful=False, reason=f"{', '.join(p.name for p in mine)}: {why}")
        try:
            if mine:
                self._candidate(mine)
        except ConfigError as exc:
            for param in mine:  # rclpy gave the refused value's type to a dynamically typed parameter's descriptor
                self._node.describe_parameter(param.name).type = self._node.get_parameter(param.name).type_.value
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _accept(self, params: list[Parameter]) -> None:
        mine = [p for p in params if p.name in self._names]
        if mine:
            self._latest = self._candidate(mine)
            shown = ", ".join(f"{p.name} = {p.value!r}" for p in mine)
            self._node.get_logger().info(f"parameter set: {shown}; it takes effect {self._safe_point}")

    def take(self) -> T | None:
        """At the node's safe point: the config set since the last call (each change logged), else None."""
        latest = self._latest
        if latest is self.value:
            return None
        old, new = flatten(_tree(self.value), self._prefix), flatten(_tree(latest), self._prefix)
        changes = ", ".join(f"{k} {old[k]!r} -> {new[k]!r}" for k in new if new[k] != old[k])
        self.value = latest
        self._node.get_logger().info(f"parameters in force: {changes or 'no change'}")
        return latest


def _live_floats(node: Node) -> set[str]:
    """The node's live float parameters, which its one pre-set callback sets as floats when given an integer (rclpy
    joins what each pre-set callback returns: one callback per node)."""
    floats = node.__dict__.get("_qdp_live_floats")
    if floats is None:
        floats = node.__dict__["_qdp_live_floats"] = set()
        node.add_pre_set_parameters_callback(
            lambda params: [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                            if p.name in floats and p.type_ is Parameter.Type.INTEGER else p for p in params])
    return floats


def declare_live_config(node: Node, cls: type[T], live: Collection[str], safe_point: str, prefix: str = "",
                        default: T | None = None, refusal: Callable[[T], str] | None = None) -> LiveConfig[T]:
    """`declare_config`, but the fields named in `live` (dotted below `prefix`) may be set while the node runs;
    `safe_point` says in words when a set takes effect ("at the next goal"), for the log and the descriptions.
    `refusal(config)`, if given, says why the configured node takes no live set ("" where it does): a set is then
    refused with that reason."""
    unknown = sorted(set(live) - set(_leaf_types(cls)))
    if unknown:
        raise TypeError(f"{cls.__name__} has no field(s) {unknown} to declare live")
    value = _declare_config(node, cls, prefix, default, live, safe_point)
    return LiveConfig(node, cls, prefix, value, live, safe_point, refusal)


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
