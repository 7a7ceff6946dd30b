"""Load the simulator config from its YAML (config/sim.yaml by default), strictly."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qdp_common.config import dataclass_from_dict, load_config, load_ros_yaml
from qdp_common.paths import config_dir
from qdp_franka_sim.core.config import SimConfig

NODE_NAME = "sim_node"
NODE_KEY = "node"
"""sim_node's own settings (SimNodeConfig) share its parameters file; they are not the simulator's."""


def load_sim_config(path: Path | None = None) -> SimConfig:
    """SimConfig from `path` (default config/sim.yaml); ConfigError names the file and field on bad input."""
    return load_config(SimConfig, path if path is not None else config_dir() / "sim.yaml", NODE_NAME)


def load_profiled_sim_config(profile: Path | None = None, base: Path | None = None) -> SimConfig:
    """The SimConfig sim_node runs with under a params-file profile: `base` (default config/sim.yaml) with
    `profile` (default config/bringup.yaml) laid over it key by key, as ROS applies a second --params-file;
    the profile's `node.*` settings are left out."""
    base = base if base is not None else config_dir() / "sim.yaml"
    profile = profile if profile is not None else config_dir() / "bringup.yaml"
    merged = _merge(load_ros_yaml(base, NODE_NAME), load_ros_yaml(profile, NODE_NAME))
    merged.pop(NODE_KEY, None)
    return dataclass_from_dict(SimConfig, merged, where=f"{base} + {profile} [{NODE_NAME}]")


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = (_merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping)
                    else value)
    return out
