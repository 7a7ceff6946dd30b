"""The simulated Kinect's stream settings: rate, resolution, encodings, stamps (camera_node's parameters).

The camera's geometry (intrinsics, lens distortion, pose) stays in one place, config/camera_calibration.yaml
(`CameraCalibration`); the stream renders it at `image_scale` times its resolution.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from qdp_common.core.robot import JointNaming
from qdp_common.fields import bounded, check_bounds


@dataclass(frozen=True)
class CameraStreamConfig:
    """Rate, resolution and encodings of the simulated Azure Kinect."""

    rate_hz: float = bounded(2.0, 0.1, 30.0)
    """Images per second of sim time (the Kinect offers 5, 15 and 30; rendering on the CPU costs 0.2-0.3 s
    per 1280 x 720 frame, so the default is lower)."""
    image_scale: float = bounded(1.0, 0.1, 2.0)
    """Resolution as a multiple of the sim camera's (1280 x 720 at 1.0; 0.5 gives 640 x 360), focal lengths scaled
    alike."""
    render_arm: bool = True
    """Draw the Panda in the images, as a real camera would see it."""
    depth_encoding: Literal["16UC1", "32FC1"] = "16UC1"
    """depth_to_rgb/image_raw encoding, as the Azure Kinect ROS driver's `depth_unit`: 16UC1 in millimetres (its
    default) or 32FC1 in metres; 0 is no reading in both."""
    depth_stamp_offset_s: float = bounded(0.004, 0.0, 0.1)
    """The depth image's stamp after the colour image's [s]: a device stamps each stream itself, so the two are
    never equal (policy_node pairs them by nearest stamp within its `image_pair_tolerance_s`)."""
    frame_id: str = "rgb_camera_link"
    """Optical frame of the images (the driver's colour camera frame)."""
    sim_config: str = ""
    """Sim YAML that holds the workspace and the depth noise ("" = config/sim.yaml)."""
    camera_calibration: str = ""
    """The camera's calibration: intrinsics, distortion, pose ("" = config/camera_calibration.yaml)."""
    noise_seed: int = bounded(0, 0, 2**31 - 1)
    """Seed of the depth noise (its size is sim.yaml's camera.depth_noise_std_m)."""
    robot: JointNaming = dataclasses.field(default_factory=JointNaming)
    """The joint names of the `joint_states` the arm is drawn from (`panda` or `fr3`)."""

    def __post_init__(self) -> None:
        check_bounds(self)

