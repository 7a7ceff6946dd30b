"""Node parameters come from config dataclasses: declared with description and range, strict on unknown keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from qdp_common.config import ConfigError
from qdp_common.fields import bounded, check_bounds, field_docs, ruled

pytestmark = pytest.mark.ros


@dataclass(frozen=True)
class Inner:
    """Nested part."""

    gain: float = bounded(2.0, 0.0, 10.0)
    """A gain [-]."""
    names: tuple[str, ...] = ("a", "b")
    """Some names."""

    def __post_init__(self) -> None:
        check_bounds(self, "inner.")


@dataclass(frozen=True)
class Outer:
    """Top level."""

    rate_hz: float = bounded(5.0, 0.1, 30.0)
    """How often [Hz]."""
    count: int = bounded(3, 1, 10)
    """How many."""
    flag: bool = True
    """Whether."""
    ceiling_hz: float = ruled(20.0, "at least rate_hz")
    """Highest rate [Hz]."""
    inner: Inner = field(default_factory=Inner)

    def __post_init__(self) -> None:
        check_bounds(self)
        if self.ceiling_hz < self.rate_hz:
            raise ValueError(f"ceiling_hz = {self.ceiling_hz} must be at least rate_hz = {self.rate_hz}")


def _node(context: Any, tmp_path: Path, yaml_text: str | None):
    import rclpy

    args = None
    if yaml_text is not None:
        path = tmp_path / "p.yaml"
        path.write_text(yaml_text)
        args = ["--ros-args", "--params-file", str(path)]
    return rclpy.create_node("params_test", context=context, cli_args=args)


def test_defaults_descriptions_and_ranges_are_declared(ros_context: Any, tmp_path: Path) -> None:
    from qdp_common.ros.params import declare_config, reject_unknown_parameters

    node = _node(ros_context, tmp_path, None)
    try:
        assert declare_config(node, Outer) == Outer()
        reject_unknown_parameters(node)
        rate = node.describe_parameter("rate_hz")
        assert rate.description == "How often [Hz]."
        assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (0.1, 30.0)
        assert node.describe_parameter("count").integer_range[0].to_value == 10
        assert node.describe_parameter("inner.gain").description == "A gain [-]."
        assert node.get_parameter("inner.names").value == ["a", "b"]
    finally:
        node.destroy_node()


def test_yaml_values_are_read_and_ints_pass_for_floats(ros_context: Any, tmp_path: Path) -> None:
    from qdp_common.ros.params import declare_config

    node = _node(ros_context, tmp_path, "params_test:\n  ros__parameters:\n    rate_hz: 2\n    inner: {gain: 0.5}\n")
    try:
        assert declare_config(node, Outer) == Outer(rate_hz=2.0, inner=Inner(gain=0.5))
    finally:
        node.destroy_node()


def test_out_of_range_value_is_refused_naming_the_parameter(ros_context: Any, tmp_path: Path) -> None:
    from qdp_common.ros.params import declare_config

    node = _node(ros_context, tmp_path, "params_test:\n  ros__parameters:\n    rate_hz: 99.0\n    flag: maybe\n")
    try:
        with pytest.raises(ConfigError, match=r"parameter rate_hz: 99.0 is not allowed; expected a number in "
                                              r"\[0.1, 30\]$"):
            declare_config(node, Outer)
    finally:
        node.destroy_node()
    node = _node(ros_context, tmp_path, "params_test:\n  ros__parameters:\n    flag: maybe\n")
    try:
        with pytest.raises(ConfigError, match=r"parameter flag: maybe is not allowed; expected true or false$"):
            declare_config(node, Outer)
    finally:
        node.destroy_node()


def test_check_only_stops_a_node_once_its_parameters_are_checked(ros_context: Any, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from qdp_common.ros.params import ParametersChecked, declare_config, parameters_checked

    node = _node(ros_context, tmp_path, "params_test:\n  ros__parameters:\n    rate_hzz: 2.0\n")
    try:
        declare_config(node, Outer)
        monkeypatch.setenv("QDP_CHECK_ONLY", "1")
        with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['rate_hzz'\] \(did you mean rate_hz\?\)"):
            parameters_checked(node)  # an unknown parameter is refused first
    finally:
        node.destroy_node()
    node = _node(ros_context, tmp_path, None)
    try:
        declare_config(node, Outer)
        with pytest.raises(ParametersChecked):
            parameters_checked(node)
        monkeypatch.delenv("QDP_CHECK_ONLY")
        parameters_checked(node)  # without it, the node goes on
    finally:
        node.destroy_node()


def test_unknown_yaml_key_is_an_error(ros_context: Any, tmp_path: Path) -> None:
    from qdp_common.ros.params import declare_config, reject_unknown_parameters

    node = _node(ros_context, tmp_path, "params_test:\n  ros__parameters:\n    rate_hzz: 2.0\n")
    try:
        declare_config(node, Outer)
        with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['rate_hzz'\]"):
            reject_unknown_parameters(node)
    finally:
        node.destroy_node()


def test_field_docs_read_the_docstrings_under_fields() -> None:
    from qdp_franka_sim.core.runner import SimNodeConfig

    docs = field_docs(SimNodeConfig)
    assert "torque command" in docs["lockstep"] and "brake" in docs["command_timeout_s"]
    with pytest.raises(ValueError, match=r"node.tick_s = 5.0 must be within \[0.001, 0.5\]"):
        SimNodeConfig(tick_s=5.0)


@pytest.mark.parametrize("module, cls, yaml_files", [
    ("qdp_franka_sim.ros.sim_node", "SimNode", ["sim.yaml", "bringup.yaml"]),
    ("qdp_primitives.ros.primitives_node", "PrimitivesNode", ["primitives.yaml", "bringup.yaml"]),
    ("qdp_bringup.ros.recorder_node", "RecorderNode", ["recorder.yaml"]),
    ("qdp_perception.ros.camera_node", "CameraNode", ["camera.yaml"]),
    ("qdp_perception.ros.coverage_node", "CoverageNode", ["coverage.yaml"]),
])
def test_shipped_yaml_files_only_hold_declared_parameters(module: str, cls: str, yaml_files: list[str]) -> None:
    # Every key of every node's YAML is declared by that node (the strict check would refuse it otherwise).
    import importlib

    import yaml

    from qdp_common.paths import config_dir

    node_name = {"SimNode": "sim_node", "PrimitivesNode": "primitives_node", "RecorderNode": "recorder_node",
                 "CameraNode": "camera_node", "CoverageNode": "coverage_node"}[cls]
    importlib.import_module(module)
    declared = _declared_names(module, cls)
    for name in yaml_files:
        doc = yaml.safe_load((config_dir() / name).read_text())
        if node_name not in doc:
            continue
        keys = set(_flatten(doc[node_name]["ros__parameters"]))
        assert keys <= declared, f"{name}: {sorted(keys - declared)} not declared by {cls}"


def _flatten(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out += _flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


_NODE_CONFIGS = {
    "SimNode": [("", "qdp_franka_sim.core.config:SimConfig"), ("node.", "qdp_franka_sim.core.runner:SimNodeConfig")],
    "PrimitivesNode": [("", "qdp_primitives.core.load:PrimitivesNodeConfig"),
                       ("workspace.", "qdp_common.workspace:Workspace"),
                       ("node.", "qdp_primitives.core.stepper:ExecutionConfig"),
                       ("gripper.", "qdp_primitives.core.stepper:GripperConfig")],
    "RecorderNode": [("", "qdp_bringup.ros.recorder_node:RecorderConfig")],
    "CameraNode": [("", "qdp_perception.core.stream:CameraStreamConfig")],
    "PolicyNode": [("", "qdp_policy.core.deploy:PolicyNodeConfig")],
    "CoverageNode": [("", "qdp_perception.core.camera_coverage:CoverageNodeConfig")],
}
"""The config dataclasses each node declares, with their parameter prefixes."""


def _declared_names(module: str, cls: str) -> set[str]:
    import dataclasses
    import typing

    configs = _NODE_CONFIGS[cls]
    import importlib

    def walk(tp: type, prefix: str) -> set[str]:
        names = set()
        hints = typing.get_type_hints(tp)
        for f in dataclasses.fields(tp):
            sub = hints[f.name]
            if isinstance(sub, type) and dataclasses.is_dataclass(sub):
                names |= walk(sub, f"{prefix}{f.name}.")
            else:
                names.add(f"{prefix}{f.name}")
        return names

    out: set[str] = set()
    for prefix, ref in configs:
        mod, name = ref.split(":")
        out |= walk(getattr(importlib.import_module(mod), name), prefix)
    return out


def test_a_live_parameter_is_checked_at_once_and_in_force_at_the_safe_point(ros_context: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from qdp_common.ros.params import declare_live_config

    node = _node(ros_context, tmp_path, None)
    try:
        live = declare_live_config(node, Outer, ("rate_hz", "inner.gain"), "at the next tick")
        assert node.set_parameters([Parameter("rate_hz", value=2.0)])[0].successful
        assert node.set_parameters([Parameter("inner.gain", value=3)])[0].successful  # an int for a float, as in YAML
        assert live.value == Outer(), "nothing changes before the safe point"
        assert live.take() == Outer(rate_hz=2.0, inner=Inner(gain=3.0)) == live.value
        assert live.take() is None, "taken once"
        assert node.get_parameter("inner.gain").type_ is Parameter.Type.DOUBLE, "an int is set as a float"
        # refused by the range, or by the loader's own checks, the old value kept
        refused = node.set_parameters([Parameter("rate_hz", value=99)])[0]
        assert not refused.successful and refused.reason.startswith("Parameter rate_hz out of range")
        refused = node.set_parameters([Parameter("rate_hz", value=25.0)])[0]
        assert not refused.successful and refused.reason.endswith("ceiling_hz = 20.0 must be at least rate_hz = 25.0")
        refused = node.set_parameters([Parameter("rate_hz", value="fast")])[0]
        assert not refused.successful and "expected float, got str 'fast'" in refused.reason
        assert node.get_parameter("rate_hz").value == 2.0 and live.take() is None
        assert node.describe_parameter("rate_hz").type == Parameter.Type.DOUBLE.value, "the type stays"
        other = declare_live_config(node, Inner, ("gain",), "at once", prefix="other.")  # a second one on the node
        assert node.set_parameters([Parameter("other.gain", value=4)])[0].successful
        assert other.take() == Inner(gain=4.0) and live.take() is None
        assert [p.value for p in node.get_parameters(["other.gain", "inner.gain"])] == [4.0, 3.0]
        read_only = node.set_parameters([Parameter("count", value=4)])[0]
        assert (read_only.successful, read_only.reason) == (False, "Trying to set a read-only parameter: count.")
        assert node.describe_parameter("count").read_only and not node.describe_parameter("rate_hz").read_only
        assert node.describe_parameter("rate_hz").description == "How often [Hz]. [live: a set takes effect at the " \
                                                                "next tick]"
    finally:
        node.destroy_node()


def test_declare_config_makes_every_parameter_read_only(ros_context: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from qdp_common.ros.params import declare_config

    node = _node(ros_context, tmp_path, None)
    try:
        declare_config(node, Outer)
        result = node.set_parameters([Parameter("inner.gain", value=1.0)])[0]
        assert not result.successful and "read-only" in result.reason
    finally:
        node.destroy_node()


def _numeric_fields_without_a_rule(cls: type, prefix: str = "") -> list[str]:
    import dataclasses
    import typing

    from qdp_common.fields import field_range, field_rule

    out = []
    hints = typing.get_type_hints(cls)
    for f in (f for f in dataclasses.fields(cls) if f.init):
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out += _numeric_fields_without_a_rule(tp, f"{prefix}{f.name}.")
        elif {int, float} & {tp, *typing.get_args(tp)} and not (field_range(f) or field_rule(f)):
            out.append(f"{prefix}{f.name}")
    return out


@pytest.mark.parametrize("ref", [ref for refs in _NODE_CONFIGS.values() for _, ref in refs])
def test_every_numeric_parameter_carries_its_range_or_rule(ref: str) -> None:
    import importlib

    mod, name = ref.split(":")
    assert _numeric_fields_without_a_rule(getattr(importlib.import_module(mod), name)) == []


def test_descriptors_carry_choices_and_rules(ros_context: Any, tmp_path: Path) -> None:
    from qdp_common.ros.params import declare_config
    from qdp_primitives.core.load import PrimitivesNodeConfig

    node = _node(ros_context, tmp_path, None)
    try:
        declare_config(node, PrimitivesNodeConfig)
        assert node.describe_parameter("robot.joint_prefix").additional_constraints == "one of ['panda', 'fr3']"
        lifts = node.describe_parameter("primitives.lift_heights_m").additional_constraints
        assert lifts == "every item within [0.02, 0.8]; a non-empty, strictly increasing list"
        zone = node.describe_parameter("impedance.joint_limit_zone_rad")
        assert zone.floating_point_range[0].to_value == 0.5
        assert zone.additional_constraints == "at least joint_limit_margin_rad"
    finally:
        node.destroy_node()


def test_docs_list_the_live_parameters_the_nodes_declare() -> None:
    import re

    from qdp_bringup.ros import recorder_node
    from qdp_perception.ros import coverage_node
    from qdp_policy.ros import policy_node
    from qdp_primitives.ros import primitives_node

    text = (Path(__file__).resolve().parents[1] / "docs" / "ros2_cli.md").read_text()
    table = text.split("## Parameters: live or read-only")[1]
    rows = {node: re.findall(r"`([^`]+)`", names) for node, names in re.findall(r"^\| (\w+) \| (.*?) \|", table, re.M)}
    assert rows == {"node": [], "policy_node": list(policy_node.LIVE), "recorder_node": list(recorder_node.LIVE),
                    "primitives_node": list(primitives_node.LIVE_GAINS), "coverage_node": list(coverage_node.LIVE)}


def test_a_node_may_refuse_its_live_parameters_in_a_configuration(ros_context: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from qdp_common.ros.params import declare_live_config

    node = _node(ros_context, tmp_path, None)
    try:
        live = declare_live_config(node, Outer, ("rate_hz",), "at the next tick", default=Outer(flag=False),
                                   refusal=lambda c: "" if c.flag else "flag is off")
        result = node.set_parameters([Parameter("rate_hz", value=2.0)])[0]
        assert (result.successful, result.reason) == (False, "rate_hz: flag is off")
        assert node.get_parameter("rate_hz").value == 5.0 and live.take() is None
    finally:
        node.destroy_node()
