"""Load the simulator config from its YAML (config/sim.yaml by default), strictly."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qdp_common.config import dataclass_from_dict, load_ros_yaml
from qdp_common.core.camera import load_camera_calibration
from qdp_common.paths import config_dir
from qdp_franka_sim.core.config import SimConfig

NODE_NAME = "sim_node"
NODE_KEY = "node"
"""sim_node's own settings (SimNodeConfig) share its parameters file; they are not the simulator's."""


def load_sim_config(path: Path | None = None, calibration: Path | None = None) -> SimConfig:
    """SimConfig from `path` (default config/sim.yaml), its camera's geometry from `calibration` (default
    config/camera_calibration.yaml); ConfigError / CameraCalibrationError names the file and field on bad input."""
    path = path if path is not None else config_dir() / "sim.yaml"
    return _build(load_ros_yaml(path, NODE_NAME), f"{path} [{NODE_NAME}]", calibration)


def load_profiled_sim_config(profile: Path | None = None, base: Path | None = None) -> SimConfig:
    """The SimConfig sim_node runs with under a params-file profile: `base` (default config/sim.yaml) with
    `profile` (default config/bringup.yaml) laid over it key by key, as ROS applies a second --params-file;
    the profile's `node.*` settings are left out."""
    base = base if base is not None else config_dir() / "sim.yaml"
    profile = profile if profile is not None else config_dir() / "bringup.yaml"
    merged = _merge(load_ros_yaml(base, NODE_NAME), load_ros_yaml(profile, NODE_NAME))
    merged.pop(NODE_KEY, None)
    return _build(merged, f"{base} + {profile} [{NODE_NAME}]", None)


def _build(params: Mapping[str, Any], where: str, calibration: Path | None) -> SimConfig:
    """SimConfig of `params`, with the camera calibration read from its own file (the one source of the camera's
    geometry: CameraConfig.calibration is no key of sim.yaml)."""
    cfg = dataclass_from_dict(SimConfig, params, where=where)
    return dataclasses.replace(cfg, camera=cfg.camera.with_calibration(load_camera_calibration(calibration)))


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = (_merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping)
                    else value)
    return out
