"""qdp_common.config: strict YAML -> frozen dataclass loading with errors that say where."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from qdp_common.config import ConfigError, dataclass_from_dict, load_config, load_ros_yaml


@dataclass(frozen=True)
class CameraConfig:
    width_px: int
    """Image width [px]."""
    height_px: int
    """Image height [px]."""
    fov_deg: float = 60.0
    """Vertical field of view [deg]."""

    def __post_init__(self) -> None:
        if not 0 < self.fov_deg < 180:
            raise ValueError(f"fov_deg={self.fov_deg} outside (0, 180)")


@dataclass(frozen=True)
class PolicyConfig:
    primitive: Literal["pick_and_place", "drag", "dynamic"]
    """Primitive to run."""
    lift_height_m: float
    """Lift height [m]."""
    workspace_min_m: tuple[float, float, float]
    """Lower workspace corner (x, y, z) [m]."""
    camera: CameraConfig
    """Camera model."""
    seeds: tuple[int, ...] = ()
    """Evaluation seeds."""
    checkpoint: str | None = None
    """Checkpoint path, or None for a fresh network."""
    verbose: bool = False
    """Log every step."""


GOOD_YAML = """\
policy_node:
  ros__parameters:
    primitive: drag
    lift_height_m: 1            # an int where a float is expected is fine
    workspace_min_m: [0.2, -0.3, 0]
    camera:
      width_px: 128
      height_px: 96
    seeds: [1, 2, 3]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "policy.yaml"
    path.write_text(text)
    return path


def good_dict() -> dict:
    return {
        "primitive": "dynamic",
        "lift_height_m": 0.1,
        "workspace_min_m": [0.2, -0.3, 0.0],
        "camera": {"width_px": 64, "height_px": 64},
    }


def test_good_load_builds_nested_frozen_dataclass(tmp_path: Path) -> None:
    cfg = load_config(PolicyConfig, write(tmp_path, GOOD_YAML), "policy_node")
    assert cfg == PolicyConfig(
        primitive="drag",
        lift_height_m=1.0,
        workspace_min_m=(0.2, -0.3, 0.0),
        camera=CameraConfig(width_px=128, height_px=96),
        seeds=(1, 2, 3),
    )
    assert type(cfg.lift_height_m) is float and type(cfg.workspace_min_m[2]) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.lift_height_m = 0.3  # type: ignore[misc]


def test_load_ros_yaml_returns_nested_parameters(tmp_path: Path) -> None:
    params = load_ros_yaml(write(tmp_path, GOOD_YAML), "policy_node")
    assert params["camera"] == {"width_px": 128, "height_px": 96}


def test_unknown_key_is_an_error_naming_file_and_field(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD_YAML.replace("      height_px: 96", "      height_px: 96\n      heigth_px: 1"))
    with pytest.raises(ConfigError, match=r"policy\.yaml \[policy_node\]\.camera: unknown key\(s\) \['heigth_px'\]"):
        load_config(PolicyConfig, path, "policy_node")


def test_missing_required_key_is_an_error() -> None:
    data = good_dict()
    del data["lift_height_m"]
    with pytest.raises(ConfigError, match=r"cfg: missing required key\(s\) \['lift_height_m'\]"):
        dataclass_from_dict(PolicyConfig, data, "cfg")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("lift_height_m", "0.1", r"cfg\.lift_height_m: expected float, got str"),
        ("lift_height_m", True, r"cfg\.lift_height_m: expected float, got bool"),
        ("verbose", 1, r"cfg\.verbose: expected bool, got int"),
        ("seeds", [1, 2.5], r"cfg\.seeds\[1\]: expected int, got float"),
        ("workspace_min_m", [0.0, 0.0], r"cfg\.workspace_min_m: expected 3 items, got 2"),
        ("workspace_min_m", 0.0, r"cfg\.workspace_min_m: expected a list"),
        ("primitive", "fling", r"cfg\.primitive: 'fling' is not one of"),
        ("camera", {"width_px": 64.0, "height_px": 64}, r"cfg\.camera\.width_px: expected int, got float"),
        ("checkpoint", 3, r"cfg\.checkpoint: 3 fits none of"),
    ],
)
def test_wrong_type_is_an_error_naming_the_field(key: str, value: object, message: str) -> None:
    data = {**good_dict(), key: value}
    with pytest.raises(ConfigError, match=message):
        dataclass_from_dict(PolicyConfig, data, "cfg")


def test_optional_field_accepts_none_and_value() -> None:
    assert dataclass_from_dict(PolicyConfig, {**good_dict(), "checkpoint": None}, "cfg").checkpoint is None
    assert dataclass_from_dict(PolicyConfig, {**good_dict(), "checkpoint": "a.pt"}, "cfg").checkpoint == "a.pt"


def test_range_check_in_post_init_becomes_config_error_with_location() -> None:
    data = {**good_dict(), "camera": {"width_px": 64, "height_px": 64, "fov_deg": 200}}
    with pytest.raises(ConfigError, match=r"cfg\.camera: fov_deg=200\.0 outside \(0, 180\)"):
        dataclass_from_dict(PolicyConfig, data, "cfg")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("other_node:\n  ros__parameters: {}\n", r"no top-level key 'policy_node' \(found \['other_node'\]\)"),
        ("policy_node:\n  lift_height_m: 0.1\n", r"must hold exactly one key 'ros__parameters'"),
        ("policy_node:\n  ros__parameters: [1, 2]\n", r"ros__parameters must be a mapping"),
        ("policy_node: [unclosed\n", r"not valid YAML"),
    ],
)
def test_malformed_ros_yaml_is_an_error(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_ros_yaml(write(tmp_path, text), "policy_node")


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nope.yaml: cannot read config file"):
        load_ros_yaml(tmp_path / "nope.yaml", "policy_node")


def test_non_dataclass_is_a_programming_error() -> None:
    with pytest.raises(TypeError, match="needs a dataclass type"):
        dataclass_from_dict(dict, {}, "cfg")  # type: ignore[arg-type]
