"""A model-based robot self-filter: which pixels of a camera image see the arm, from its joint positions.

The top-down camera sees the Panda wherever it stands: even at the ready posture (panda.HOME_Q, where every
goal ends) its hand and upper links fill the near edge of the policy's view, and its depth stands above the
table, so the depth-based cloth mask takes it for cloth. The policy was trained with the fast gripper, in
images without an arm; shown the arm, it chose a different first move on 10 of 10 evaluation cloths. A real
system filters its own body out of the camera data from the robot model, the measured joint positions and the
camera calibration (as ROS's robot_self_filter does for point clouds); this does the same for images: it
renders the robot model alone, in its own PyBullet client, at the given joint positions from the given camera,
and returns the robot's pixels, grown by `margin_px` for the edges that resizing blends.
`qdp_policy.core.observation.mask_robot` then shows those pixels as bare table.

The robot's base is the world origin, as in the simulator (qdp_franka_sim.core.panda.PandaBody).
"""

from __future__ import annotations

import cv2
import numpy as np
import pybullet as pb

from qdp_common.core.camera import Camera
from qdp_franka_sim.core.panda import PandaBody
from qdp_franka_sim.core.world import render_tiny

DEFAULT_MARGIN_PX = 2
"""Pixels added around the rendered robot (the policy's 128 px view blends one source pixel in 5.6 across an
edge; two cover it)."""


class RobotSelfFilter:
    """`mask(q, camera)`: (H, W) bool, the pixels of `camera`'s image that see the arm at joint positions `q`."""

    def __init__(self, margin_px: int = DEFAULT_MARGIN_PX) -> None:
        if not (isinstance(margin_px, int) and 0 <= margin_px <= 20):
            raise ValueError(f"self-filter margin {margin_px!r} px must be an integer in 0..20")
        self.margin_px = margin_px
        self.client = pb.connect(pb.DIRECT)
        self.panda = PandaBody(self.client)
        self._cache: tuple[tuple, np.ndarray] | None = None

    def close(self) -> None:
        """Free the PyBullet client."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __enter__(self) -> RobotSelfFilter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def mask(self, q_rad: np.ndarray, camera: Camera) -> np.ndarray:
        """(H, W) bool of `camera`'s image: the arm at (7,) `q_rad` [rad], grown by `margin_px`. The last answer
        is kept: the arm stands at the same ready posture for every image the policy acts on."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"self-filter: the arm's joint positions must be 7 finite angles [rad], got {q_rad!r}")
        if self.client is None:
            raise RuntimeError("self-filter used after close()")
        key = (tuple(np.round(q, 4)), camera.intrinsics, camera.T_world_cam.round(6).tobytes())
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1].copy()
        self.panda.reset(q)
        _rgba, _depth, seg = render_tiny(self.client, camera)
        mask = seg == self.panda.body
        if self.margin_px > 0 and mask.any():
            size = 2 * self.margin_px + 1
            mask = cv2.dilate(mask.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool)
        self._cache = (key, mask)
        return mask.copy()
