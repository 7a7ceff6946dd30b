"""Seeded crumpling: grasp one random vertex, lift until the cloth hangs free, move, drop; repeat."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.world import ClothWorld


@dataclass(frozen=True)
class CrumpleStep:
    """One grasp-lift-drop: the vertex, the lift height [m] and the drop point on the table [m]."""

    vertex_id: int
    lift_height_m: float
    drop_xy_m: tuple[float, float]


def crumple(world: ClothWorld, gripper: FastGripper, rng: np.random.Generator) -> list[CrumpleStep]:
    """Crumple the cloth in `world` in place; return what was done (for the task file's record)."""
    cfg = world.config.crumple
    assert world.cloth_params is not None
    longer_edge = max(world.cloth_params.width_m, world.cloth_params.length_m)
    cx, cy = world.config.workspace.centre_xy_m
    steps: list[CrumpleStep] = []
    for _ in range(int(rng.integers(cfg.repetitions[0], cfg.repetitions[1] + 1))):
        vertices = world.vertices()
        vid = int(rng.integers(0, vertices.shape[0]))
        start = vertices[vid]
        gripper.move(start)
        gripper.attach(vid)
        lift = cfg.lift_factor * longer_edge
        offset = rng.uniform(-cfg.drop_offset_m, cfg.drop_offset_m, size=2)
        drop_xy = (cx + float(offset[0]), cy + float(offset[1]))
        above = np.array([start[0], start[1], lift])
        top = np.array([drop_xy[0], drop_xy[1], lift])
        gripper.travel(above, cfg.lift_speed_mps)  # straight up until the cloth hangs free
        gripper.travel(top, 0.5 * cfg.lift_speed_mps)
        world.run_for(1.0, lambda _i, top=top: gripper.move(top))  # let the swing die down
        # Lay it down while moving sideways, so it lands in folds around the drop point, then let go.
        heading = rng.uniform(0.0, 2.0 * np.pi)
        drape = 0.5 * cfg.drape_m * np.array([np.cos(heading), np.sin(heading), 0.0])
        gripper.travel(top - drape, 0.5 * cfg.lift_speed_mps)
        gripper.travel(np.array([drop_xy[0], drop_xy[1], cfg.release_height_m]) + drape, cfg.lift_speed_mps)
        gripper.release()
        world.run_for(cfg.settle_s)
        steps.append(CrumpleStep(vid, lift, drop_xy))
    return steps
