"""`ros2 node list` and `ros2 param list | get | set | describe NODE ...` (rcl_interfaces' parameter services).

As ros2cli's: a set the node refuses prints "Setting parameter failed: REASON" on stderr and exits 0 (the
command itself worked); `describe` prints each descriptor in ros2cli's layout."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import yaml

from qdp_ros2cli.core.ament import CliError
from qdp_ros2cli.ros.session import DISCOVERY_S, call, cli_node, find_node, full_name, settle, visible

SERVICE_TIMEOUT_S = 10.0
VALUE_LABELS = {1: ("Boolean value is", "bool_value"), 2: ("Integer value is", "integer_value"),
                3: ("Double value is", "double_value"), 4: ("String value is", "string_value"),
                5: ("Byte values are", "byte_array_value"), 6: ("Boolean values are", "bool_array_value"),
                7: ("Integer values are", "integer_array_value"), 8: ("Double values are", "double_array_value"),
                9: ("String values are", "string_array_value")}
"""rcl_interfaces/msg/ParameterType -> how `ros2 param get` prints it, and the ParameterValue field."""


def node_list(args: argparse.Namespace) -> int:
    with cli_node() as (node, executor):
        settle(node, executor)
        names = {full_name(n, ns) for n, ns in node.get_node_names_and_namespaces()}
        for name in sorted(names):
            if args.all or visible(name):
                print(name)
    return 0


def _client(node: Any, srv_type: type, target: str, suffix: str) -> Any:
    return node.create_client(srv_type, f"{target}/{suffix}")


def _names(node: Any, executor: Any, target: str) -> list[str]:
    from rcl_interfaces.srv import ListParameters

    response = call(executor, _client(node, ListParameters, target, "list_parameters"), ListParameters.Request(),
                    SERVICE_TIMEOUT_S)
    return sorted(response.result.names)


def param_list(args: argparse.Namespace) -> int:
    with cli_node() as (node, executor):
        target = find_node(node, executor, args.node_name, DISCOVERY_S)
        for name in _names(node, executor, target):
            print(f"  {name}")
    return 0


def param_get(args: argparse.Namespace) -> int:
    from rcl_interfaces.srv import GetParameters

    with cli_node() as (node, executor):
        target = find_node(node, executor, args.node_name, DISCOVERY_S)
        response = call(executor, _client(node, GetParameters, target, "get_parameters"),
                        GetParameters.Request(names=[args.parameter_name]), SERVICE_TIMEOUT_S)
        value = response.values[0] if response.values else None
        if value is None or value.type not in VALUE_LABELS:
            names = _names(node, executor, target)
            raise CliError(f"Parameter not set: '{args.parameter_name}' on {target} "
                           f"(its parameters: {', '.join(names)})")
        label, attr = VALUE_LABELS[value.type]
        shown = getattr(value, attr)
        shown = list(shown) if value.type >= 5 else shown
        print(shown if args.hide_type else f"{label}: {shown}")
    return 0


def parameter_value(text: str) -> Any:
    """The rcl_interfaces ParameterValue of a command-line value, read as YAML (as ros2cli does)."""
    from rcl_interfaces.msg import ParameterType, ParameterValue

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    result = ParameterValue()
    kinds = ((bool, ParameterType.PARAMETER_BOOL, "bool_value"),
             (int, ParameterType.PARAMETER_INTEGER, "integer_value"),
             (float, ParameterType.PARAMETER_DOUBLE, "double_value"),
             (str, ParameterType.PARAMETER_STRING, "string_value"))
    items = value if isinstance(value, list) else None
    for py_type, kind, attr in kinds:
        if items is None and type(value) is py_type:
            result.type = kind
            setattr(result, attr, value)
            return result
        if items and all(type(v) is py_type for v in items):
            result.type = kind + 5  # the *_ARRAY types follow the scalar ones, in the same order
            setattr(result, attr.replace("_value", "_array_value"), items)
            return result
    if value is None:
        raise CliError(f"Parameter value {text!r} is empty; give a bool, integer, double, string or a list of "
                       f"one of them")
    result.type, result.string_value = ParameterType.PARAMETER_STRING, text
    return result


def param_set(args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    value = parameter_value(args.value)
    with cli_node() as (node, executor):
        target = find_node(node, executor, args.node_name, DISCOVERY_S)
        response = call(executor, _client(node, SetParameters, target, "set_parameters"),
                        SetParameters.Request(parameters=[Parameter(name=args.parameter_name, value=value)]),
                        SERVICE_TIMEOUT_S)
        result = response.results[0]
        if result.successful:
            print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
        else:
            print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return 0


TYPE_NAMES = {0: "not set", 1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
              6: "boolean array", 7: "integer array", 8: "double array", 9: "string array"}
"""rcl_interfaces/msg/ParameterType -> its name in `ros2 param describe` (ros2param.api.get_parameter_type_string)."""


def descriptor_lines(descriptor: Any) -> list[str]:
    """A ParameterDescriptor as ros2cli's `ros2 param describe` prints it."""
    lines = [f"Parameter name: {descriptor.name}", f"  Type: {TYPE_NAMES[descriptor.type]}"]
    if descriptor.description:
        lines.append(f"  Description: {descriptor.description}")
    lines.append("  Constraints:")
    if descriptor.read_only:
        lines.append("    Read only: true")
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        lines += [f"    Min value: {ranges[0].from_value}", f"    Max value: {ranges[0].to_value}"]
        if ranges[0].step:
            lines.append(f"    Step: {ranges[0].step}")
    if descriptor.additional_constraints:
        lines.append(f"    Additional constraints: {descriptor.additional_constraints}")
    return lines


def param_describe(args: argparse.Namespace) -> int:
    from rcl_interfaces.srv import DescribeParameters

    with cli_node() as (node, executor):
        target = find_node(node, executor, args.node_name, DISCOVERY_S)
        response = call(executor, _client(node, DescribeParameters, target, "describe_parameters"),
                        DescribeParameters.Request(names=args.parameter_names), SERVICE_TIMEOUT_S)
        for descriptor in response.descriptors:
            print("\n".join(descriptor_lines(descriptor)))
    return 0
