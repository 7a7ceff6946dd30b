"""A render-only copy of the simulated scene, for a camera running in its own process.

The camera node does not own the simulation: it receives the cloth's vertices (and the arm's joint
positions) and sets them on its own PyBullet world, which is never simulated forward. PyBullet draws a soft
body from its node positions only after a step, so each update takes one step of 1 us with gravity off;
the springs' rest lengths are the positions just set (resetMeshData), so nothing moves (measured: 0.3 um).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb

from qdp_common.core.camera import Camera
from qdp_franka_sim.core.config import ClothParams, SimConfig
from qdp_franka_sim.core.world import ClothWorld, RenderResult

_MIRROR_STEP_S = 1e-6
_MIRROR_CONFIG_STEP_S = 1e-4
"""The mirror's world is built with the smallest allowed step, so any cloth passes the stability check."""


class SceneMirror:
    """Mirrors cloth vertices and arm joints into a PyBullet world and renders it."""

    def __init__(self, config: SimConfig, render_arm: bool) -> None:
        physics = dataclasses.replace(config.physics, time_step_s=_MIRROR_CONFIG_STEP_S)
        self._config = dataclasses.replace(config, with_arm=render_arm, physics=physics)
        self.world = ClothWorld(self._config)
        self._key: tuple[int, tuple[float, ...]] | None = None

    def close(self) -> None:
        """Free the PyBullet client."""
        self.world.close()

    def update(self, vertices_m: np.ndarray, rgba: tuple[float, float, float, float],
               q_arm_rad: np.ndarray | None) -> None:
        """Show the cloth at (N*N, 3) `vertices_m` [m] in colour `rgba`, the arm at (7,) `q_arm_rad` if given."""
        v = np.asarray(vertices_m, dtype=np.float64)
        n = int(round(np.sqrt(len(v))))
        if n * n != len(v):
            raise ValueError(f"{len(v)} cloth vertices do not make a square grid")
        key = (n, tuple(round(c, 3) for c in rgba))
        if key != self._key:
            self._rebuild(n, rgba, v)
            self._key = key
        client = self.world.client
        pb.resetMeshData(self.world.cloth_id, vertices=v.tolist(), physicsClientId=client)
        if q_arm_rad is not None and self.world.panda is not None:
            self.world.panda.reset(q_arm_rad)
        pb.stepSimulation(physicsClientId=client)

    def _rebuild(self, n: int, rgba: tuple[float, float, float, float], v: np.ndarray) -> None:
        physics = dataclasses.replace(self._config.physics, grid_per_edge=n)
        self.world.config = dataclasses.replace(self._config, physics=physics)
        extent = np.ptp(v[:, :2], axis=0).clip(0.1, 1.0)  # only the vertices' positions are drawn
        cloth = ClothParams(width_m=float(extent[0]), length_m=float(extent[1]), mass_kg=0.2, stretch_stiffness=80.0,
                            bend_stiffness=0.1, damping=0.02, friction=0.8, rgba=tuple(rgba))
        self.world.reset(cloth)
        pb.setGravity(0, 0, 0, physicsClientId=self.world.client)
        pb.setTimeStep(_MIRROR_STEP_S, physicsClientId=self.world.client)

    def render(self, camera: Camera) -> RenderResult:
        """RGB, depth and cloth mask of the mirrored scene."""
        return self.world.render(camera)
