"""The main job until the node graph exists: one simulated unfolding episode with scripted actions.

Crumple a seeded cloth, then repeat a scripted grasp-and-move with the fast gripper: take the cloth corner
that is farthest from where it lies when the cloth is flat at the workspace centre, lift it, carry
it there, lay it down. Prints coverage per step and saves before/after images (colour and depth, the
Kinect-like view and the policy's 128 px view) under --out.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from qdp_common import cli
from qdp_franka_sim.core.config import SimConfig
from qdp_franka_sim.core.crumple import crumple
from qdp_franka_sim.core.gripper import FastGripper
from qdp_franka_sim.core.load import load_sim_config
from qdp_franka_sim.core.scripted import scripted_corner_action
from qdp_franka_sim.core.tasks import sim_config_file
from qdp_franka_sim.core.world import ClothWorld, RenderResult

LIFT_HEIGHT_M = 0.1
CARRY_SPEED_MPS = 0.3
HOME_OFFSET_Z_M = 0.3


def pick_and_place(gripper: FastGripper, pick: np.ndarray, place: np.ndarray) -> bool:
    """Approach, grasp, lift, carry, lower, release; returns whether the grasp held a vertex."""
    above_pick = np.array([pick[0], pick[1], LIFT_HEIGHT_M])
    gripper.travel(above_pick, CARRY_SPEED_MPS)
    gripper.travel(np.array([pick[0], pick[1], max(pick[2], 0.0)]), CARRY_SPEED_MPS)
    grasped = gripper.grasp().success
    gripper.travel(above_pick, CARRY_SPEED_MPS)
    gripper.travel(np.array([place[0], place[1], LIFT_HEIGHT_M]), CARRY_SPEED_MPS)
    gripper.travel(np.array([place[0], place[1], 0.01]), CARRY_SPEED_MPS)
    gripper.release()
    gripper.travel(np.array([place[0], place[1], HOME_OFFSET_Z_M]), CARRY_SPEED_MPS)
    gripper.world.run_for(0.5)
    return grasped


def save_views(world: ClothWorld, out: Path, tag: str) -> None:
    """Write colour and depth PNGs of both camera views."""
    cfg = world.config
    for name, camera in (("kinect", cfg.camera.camera()),
                         ("policy", cfg.camera.policy_camera())):
        view: RenderResult = world.render(camera)
        cv2.imwrite(str(out / f"{tag}_{name}_rgb.png"), cv2.cvtColor(view.rgb, cv2.COLOR_RGB2BGR))
        depth = np.clip((1.1 - view.depth_m) / 0.2, 0.0, 1.0)  # 0.9-1.1 m mapped to white-black
        cv2.imwrite(str(out / f"{tag}_{name}_depth.png"), (depth * 255).astype(np.uint8))


@cli.entry_point("qdp_sim_demo")
def main(argv: list[str] | None = None) -> int:
    parser = cli.ArgumentParser(prog="qdp_sim_demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=cli.non_negative_int, default=0)
    parser.add_argument("--steps", type=cli.positive_int, default=4, help="scripted interactions")
    parser.add_argument("--out", type=cli.output_dir, default=Path("outputs/demo"),
                        help="directory for the images (they appear there when the demo is done)")
    parser.add_argument("--config", type=sim_config_file, default=None, help="sim YAML (default config/sim.yaml)")
    args = parser.parse_args(argv)
    config = load_sim_config(args.config)
    if cli.check_only():
        return cli.checked("qdp_sim_demo")
    with cli.staged(args.out, directory=True) as images:
        coverage = _episode(config, args, images)
    print(f"[demo] coverage {coverage[0]:.3f} -> {coverage[-1]:.3f} (improvement {coverage[-1] - coverage[0]:+.3f}); "
          f"images in {args.out}/")
    return 0


def _episode(config: SimConfig, args: argparse.Namespace, out: Path) -> list[float]:
    """Crumple, then the scripted steps; before/after images into `out`; returns coverage per step."""
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    with ClothWorld(config) as world:
        cloth = config.cloth.sample(rng)
        world.reset(cloth)
        print(f"[demo] cloth {cloth.width_m:.2f} x {cloth.length_m:.2f} m, {cloth.mass_kg:.2f} kg, "
              f"stretch {cloth.stretch_stiffness:.0f} N/m, bend {cloth.bend_stiffness:.1f} N/m; crumpling...",
              flush=True)
        gripper = FastGripper(world, np.array([*config.workspace.centre_xy_m, HOME_OFFSET_Z_M]))
        crumple(world, gripper, rng)
        coverage = [world.coverage()]
        save_views(world, out, "before")
        print(f"[demo] step 0: coverage {coverage[0]:.3f}  ({time.perf_counter() - start:.1f} s)", flush=True)
        for step in range(1, args.steps + 1):
            pick, place = scripted_corner_action(world)
            grasped = pick_and_place(gripper, pick, place)
            coverage.append(world.coverage())
            print(f"[demo] step {step}: pick ({pick[0]:.2f}, {pick[1]:.2f}) -> place ({place[0]:.2f}, {place[1]:.2f}) "
                  f"{'grasped' if grasped else 'MISSED'}; coverage {coverage[-1]:.3f}  "
                  f"({time.perf_counter() - start:.1f} s, sim {world.time_s:.1f} s)", flush=True)
        save_views(world, out, "after")
    return coverage


if __name__ == "__main__":
    sys.exit(main())
