"""The simulated Kinect's stream settings: rate, resolution, encodings (camera_node's parameters).

The camera's geometry (focal length, height above the table) stays in one place, config/sim.yaml's
`camera` section (`CameraConfig`); the stream renders it at `image_scale` times its resolution.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from qdp_common.core.camera import CameraConfig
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
    depth_encoding: Literal["32FC1", "16UC1"] = "32FC1"
    """depth_to_rgb/image_raw encoding: 32FC1 in metres (the Azure Kinect ROS driver's) or 16UC1 in millimetres."""
    frame_id: str = "rgb_camera_link"
    """Optical frame of the images (the driver's colour camera frame)."""
    sim_config: str = ""
    """Sim YAML that holds the camera geometry and the workspace ("" = config/sim.yaml)."""
    noise_seed: int = bounded(0, 0, 2**31 - 1)
    """Seed of the depth noise (its size is sim.yaml's camera.depth_noise_std_m)."""

    def __post_init__(self) -> None:
        check_bounds(self)


def scaled(camera: CameraConfig, scale: float) -> CameraConfig:
    """`camera` at `scale` times its resolution, focal lengths scaled alike (same field of view)."""
    return dataclasses.replace(camera, width_px=round(camera.width_px * scale),
                               height_px=round(camera.height_px * scale), fx_px=camera.fx_px * scale,
                               fy_px=camera.fy_px * scale)
