"""Grasping cloth: attach the vertex nearest the fingertip (within a radius, else a miss), release detaches.

Two grippers share one interface:
- `FastGripper`: a collision-free kinematic point that follows a commanded Cartesian path directly
  (position and velocity set every step); used for training, where the arm's dynamics are not needed.
- `ArmGripper`: the Panda's `panda_hand_tcp` link; the cloth is anchored to the arm itself, so the arm
  feels the cloth and the cloth follows whatever the controller makes the arm do.
A grasp answers a GraspResult (qdp_common.core.robot, which the in-process driver of a primitive reads too).
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from qdp_common.core.robot import GraspResult
from qdp_franka_sim.core.world import ClothWorld


class Gripper:
    """Common grasp logic; subclasses say where the TCP is and which body/link the cloth hangs from."""

    def __init__(self, world: ClothWorld) -> None:
        self.world = world
        self._anchor: int | None = None
        self.held_vertex: int | None = None

    @property
    def is_holding(self) -> bool:
        """True while a cloth vertex is attached."""
        return self._anchor is not None

    def tcp_position(self) -> np.ndarray:
        """(3,) TCP position in the world [m]."""
        raise NotImplementedError

    def _anchor_body_link(self) -> tuple[int, int]:
        raise NotImplementedError

    def grasp(self) -> GraspResult:
        """Attach the cloth vertex nearest the TCP if it lies within the configured radius."""
        if self.is_holding:
            raise RuntimeError(f"gripper already holds vertex {self.held_vertex}: release it first")
        verts = self.world.vertices()
        dist = np.linalg.norm(verts - self.tcp_position(), axis=1)
        vid = int(np.argmin(dist))
        result = GraspResult(bool(dist[vid] <= self.world.config.gripper.grasp_radius_m), vid, float(dist[vid]))
        if result.success:
            self.attach(vid)
        return result

    def attach(self, vertex_id: int) -> None:
        """Attach a given vertex, wherever it is (used by the crumpling protocol)."""
        body, link = self._anchor_body_link()
        self._anchor = pb.createSoftBodyAnchor(self.world.cloth_id, int(vertex_id), body, link,
                                               physicsClientId=self.world.client)
        self.held_vertex = int(vertex_id)

    def release(self) -> None:
        """Detach the cloth (no-op when nothing is held)."""
        if self._anchor is not None:
            pb.removeConstraint(self._anchor, physicsClientId=self.world.client)
        self._anchor = None
        self.held_vertex = None


class FastGripper(Gripper):
    """A kinematic, collision-free point gripper that is moved by setting its pose and velocity."""

    def __init__(self, world: ClothWorld, position_m: np.ndarray) -> None:
        super().__init__(world)
        self.body = pb.createMultiBody(0.0, -1, -1, list(map(float, position_m)), useMaximalCoordinates=True,
                                       physicsClientId=world.client)
        self._position = np.asarray(position_m, dtype=float).copy()

    def tcp_position(self) -> np.ndarray:
        return self._position.copy()

    def move(self, position_m: np.ndarray, velocity_mps: np.ndarray | None = None) -> None:
        """Put the TCP at `position_m` (3,) moving at `velocity_mps` (3,) for the next physics step."""
        pos = np.asarray(position_m, dtype=float)
        vel = np.zeros(3) if velocity_mps is None else np.asarray(velocity_mps, dtype=float)
        if pos.shape != (3,) or vel.shape != (3,) or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError(f"gripper target must be finite 3-vectors, got position {pos!r}, velocity {vel!r}")
        self._position = pos.copy()
        pb.resetBasePositionAndOrientation(self.body, pos.tolist(), [0, 0, 0, 1], physicsClientId=self.world.client)
        pb.resetBaseVelocity(self.body, vel.tolist(), [0, 0, 0], physicsClientId=self.world.client)

    def travel(self, end_m: np.ndarray, speed_mps: float) -> None:
        """Move in a straight line from the current TCP position to `end_m` at constant speed, then stop."""
        start = self._position.copy()
        end = np.asarray(end_m, dtype=float)
        length = float(np.linalg.norm(end - start))
        if length < 1e-9:
            return
        if not speed_mps > 0:
            raise ValueError(f"travel speed must be positive, got {speed_mps} m/s")
        dt = self.world.config.physics.time_step_s
        n = max(1, int(np.ceil(length / speed_mps / dt)))
        velocity = (end - start) / (n * dt)

        def command(i: int) -> None:
            self.move(start + (end - start) * (i + 1) / n, velocity if i + 1 < n else np.zeros(3))

        self.world.step(n, command)

    def _anchor_body_link(self) -> tuple[int, int]:
        return self.body, -1


class ArmGripper(Gripper):
    """The Panda's TCP link as the gripper (arm mode)."""

    def __init__(self, world: ClothWorld) -> None:
        if world.panda is None:
            raise RuntimeError("arm gripper needs a world built with with_arm = true")
        super().__init__(world)
        self.panda = world.panda

    def tcp_position(self) -> np.ndarray:
        return self.panda.tcp_pose()[0]

    def _anchor_body_link(self) -> tuple[int, int]:
        return self.panda.body, self.panda.tcp_link
