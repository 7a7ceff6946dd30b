"""Coverage from the camera, as a real cell measures it: the paper's r(s) = C(s) / C_max "based on the image pixels".

C(s) is the table area of the cloth pixels of the policy's own view (`observation_coverage`): the depth-based cloth
mask (anything standing above the table, qdp_perception.core.cloth_view), each pixel counted with its footprint
(qdp_common.core.coverage.coverage_from_mask). The arm is shown as bare table first (the self-filter,
`ClothViewer.observe` with the arm's joint positions), so it never counts as cloth; cloth hidden under the arm
does not count either. Only the centred square the policy sees counts (1.19 m across at the shipped camera's 1 m
height: the workspace and a margin around it).

C_max is the flat cloth's area, which a real cell is told (`cloth_flat_area_m2`, a parameter of policy_node and
coverage_node): the cloth's known width x length, or `covered_area_m2` of one image of it spread flat; 0 takes the size
the `episode` topic gives (the sim's cloth of that episode: the sim draws a new size per episode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from qdp_common.core.coverage import coverage_from_mask
from qdp_common.core.robot import JointNaming
from qdp_common.fields import bounded, check_bounds
from qdp_perception.core.cloth_view import Observation


def observation_coverage(obs: Observation, flat_area_m2: float) -> float:
    """The coverage the camera sees in `obs` (the policy's view, the arm already shown as bare table)."""
    return coverage_from_mask(obs.cloth_mask, obs.depth_m, obs.camera, flat_area_m2)


def cloth_flat_area_m2(configured_m2: float, width_m: float, length_m: float) -> float:
    """C_max [m^2]: `configured_m2` when positive, else `width_m` x `length_m` (the episode's cloth size [m])."""
    if math.isfinite(configured_m2) and configured_m2 > 0:
        return float(configured_m2)
    if math.isfinite(width_m) and math.isfinite(length_m) and width_m > 0 and length_m > 0:
        return float(width_m * length_m)
    raise ValueError(
        f"no flat cloth area to compute coverage from the camera: cloth_flat_area_m2 is {configured_m2:g} and the "
        f"episode gives no cloth size (width {width_m:g} m, length {length_m:g} m); set `-p cloth_flat_area_m2:=AREA` "
        "to the cloth's width x length [m^2] (or qdp_common.core.coverage.covered_area_m2 of an image of it spread "
        "flat)")


@dataclass(frozen=True)
class CoverageNodeConfig:
    """coverage_node's parameters (config/coverage.yaml): the camera's coverage of the newest image pair, published
    for whatever needs the state's coverage without a policy (primitives_node's statuses on a real cell, the
    recording)."""

    period_s: float = bounded(0.5, 0.0, 60.0)
    """Measure the newest image pair at most once per this much of the images' time [s] (0 = every pair)."""
    view_side_px: int = bounded(128, 16, 1024)
    """Side of the square view the cloth is measured in [px]: the shipped policy's (config/train.yaml's
    net.image_side_px), so this node and policy_node measure a state alike."""
    cloth_flat_area_m2: float = bounded(0.0, 0.0, 4.0)
    """The flat cloth's area C_max [m^2] (its width x length); 0 = the `episode` topic's cloth size (the sim's)."""
    image_pair_tolerance_s: float = bounded(0.01, 0.0, 0.5)
    """Colour and depth are one image when their own stamps are this close [s] (qdp_perception.core.intake)."""
    camera_calibration: str = ""
    """The camera's calibration file, whose T_base_camera places the camera in the robot's frame ("" =
    config/camera_calibration.yaml); its intrinsics and distortion come from `rgb/camera_info`."""
    self_filter: bool = True
    """Show the arm's pixels as bare table, from its `joint_states` (the arm is not cloth)."""
    robot: JointNaming = field(default_factory=JointNaming)
    """The joint names of the robot's `joint_states` (`panda` or `fr3`)."""

    def __post_init__(self) -> None:
        check_bounds(self)
