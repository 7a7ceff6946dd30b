"""Node parameters come from config dataclasses: declared with description and range, strict on unknown keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from qdp_common.config import ConfigError
from qdp_common.fields import bounded, check_bounds, field_docs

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
    inner: Inner = field(default_factory=Inner)

    def __post_init__(self) -> None:
        check_bounds(self)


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
])
def test_shipped_yaml_files_only_hold_declared_parameters(module: str, cls: str, yaml_files: list[str]) -> None:
    # Every key of every node's YAML is declared by that node (the strict check would refuse it otherwise).
    import importlib

    import yaml

    from qdp_common.paths import config_dir

    node_name = {"SimNode": "sim_node", "PrimitivesNode": "primitives_node", "RecorderNode": "recorder_node",
                 "CameraNode": "camera_node"}[cls]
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


def _declared_names(module: str, cls: str) -> set[str]:
    import dataclasses
    import typing

    configs = {
        "SimNode": [("", "qdp_franka_sim.core.config:SimConfig"),
                    ("node.", "qdp_franka_sim.core.runner:SimNodeConfig")],
        "PrimitivesNode": [("", "qdp_primitives.core.load:PrimitivesNodeConfig"),
                           ("workspace.", "qdp_common.workspace:Workspace"),
                           ("node.", "qdp_primitives.core.stepper:ExecutionConfig")],
        "RecorderNode": [("", "qdp_bringup.ros.recorder_node:RecorderConfig")],
        "CameraNode": [("", "qdp_perception.core.stream:CameraStreamConfig")],
    }[cls]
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
