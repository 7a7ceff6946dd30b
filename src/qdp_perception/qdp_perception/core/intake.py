"""Reading a camera, ROS-free: its pose from the calibration file, and colour and depth paired by stamp (a device
stamps each stream itself, so the Azure Kinect driver's colour and depth never carry equal stamps: a colour image's
depth is the one nearest in time within a tolerance). qdp_perception.ros.camera_intake does the ROS side."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qdp_common import cli
from qdp_common.core.camera import load_camera_calibration


def base_camera_pose(calibration: str) -> np.ndarray:
    """(4, 4) T_base_camera of the calibration file `calibration` names ("" = config/camera_calibration.yaml);
    a missing or malformed file is a cli.UsageError naming the `camera_calibration` parameter."""
    with cli.refused_as("camera_calibration", calibration or "config/camera_calibration.yaml",
                        "a camera calibration file (config/camera_calibration.yaml's form)"):
        return load_camera_calibration(calibration or None).T_base_camera.matrix()


def nearest_pair(colour_ns: Sequence[int], depth_ns: Sequence[int], tolerance_ns: int) -> tuple[int, int] | None:
    """Indices (colour, depth) of the newest colour stamp that has a depth stamp within `tolerance_ns`, with its
    nearest depth; None when no colour has one."""
    for i in sorted(range(len(colour_ns)), key=lambda n: colour_ns[n], reverse=True):
        gaps = [abs(d - colour_ns[i]) for d in depth_ns]
        if gaps and min(gaps) <= tolerance_ns:
            return i, gaps.index(min(gaps))
    return None
