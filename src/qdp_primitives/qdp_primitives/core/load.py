"""Load the primitives' and controller's config from config/primitives.yaml, strictly."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from qdp_common.config import load_config
from qdp_common.core.robot import JointNaming
from qdp_common.paths import config_dir
from qdp_primitives.core.impedance import ImpedanceConfig
from qdp_primitives.core.primitives import PrimitiveConfig
from qdp_primitives.core.reference import Controller, ReferenceConfig

NODE_NAME = "primitives_node"


@dataclass(frozen=True)
class PrimitivesNodeConfig:
    """Everything under `primitives_node: ros__parameters:`."""

    primitives: PrimitiveConfig = field(default_factory=PrimitiveConfig)
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)
    robot: JointNaming = field(default_factory=JointNaming)
    """The joint names of the robot's joint states (`panda` or `fr3`)."""
    controller: Controller = "internal"
    """Who runs the impedance law: `internal` (this node, torques at 1 kHz in lockstep with the sim) or `external`
    (the robot's own Cartesian controller, which this node streams pose targets to: `reference.*`)."""
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    """The stream of pose targets in external mode."""


def load_primitives_config(path: Path | None = None) -> PrimitivesNodeConfig:
    """PrimitivesNodeConfig from `path` (default config/primitives.yaml); ConfigError names file and field."""
    return load_config(PrimitivesNodeConfig, path if path is not None else config_dir() / "primitives.yaml", NODE_NAME)
