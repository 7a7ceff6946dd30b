"""Load the simulator config from its YAML (config/sim.yaml by default), strictly."""

from __future__ import annotations

from pathlib import Path

from qdp_common.config import load_config
from qdp_common.paths import config_dir
from qdp_franka_sim.core.config import SimConfig

NODE_NAME = "sim_node"


def load_sim_config(path: Path | None = None) -> SimConfig:
    """SimConfig from `path` (default config/sim.yaml); ConfigError names the file and field on bad input."""
    return load_config(SimConfig, path if path is not None else config_dir() / "sim.yaml", NODE_NAME)
