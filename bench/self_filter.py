"""The robot self-filter's mask (qdp_perception.core.self_filter: the visual meshes placed by Pinocchio, projected
and filled, no physics engine) against the simulator's renderer (PyBullet's ER_TINY_RENDERER drawing the same
URDF alone, its segmentation of the arm), over a set of arm poses. Prints markdown tables; the last line is
`RESULT key=value ...`.

    .venv/bin/python bench/self_filter.py [--quick] [--full]

Poses: the ready posture (HOME_Q, where the policy sees the arm), the TCP pointing down over a grid of workspace
points at three heights (inverse kinematics from the ready posture), and the ready posture with seeded random
joint offsets (N(0, 0.3 rad), clipped to the limits). Masks without a margin, on the policy's 128 x 128 view
(`--full`: also the 1280 x 720 camera). IoU = |A & B| / |A | B|; "differ" counts the pixels in one mask only.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin
import pybullet as pb

from qdp_common.core.camera import Camera
from qdp_common.core.robot import HOME_Q
from qdp_franka_sim.core.config import SimConfig
from qdp_franka_sim.core.panda import PandaBody
from qdp_franka_sim.core.world import render_tiny
from qdp_perception.core.self_filter import RobotSelfFilter
from qdp_primitives.core.impedance import TCP_FRAME, panda_arm_model

from report import table

HEIGHTS_M = (0.005, 0.15, 0.4)
"""TCP heights of the workspace poses [m]: at the cloth, mid-lift, high."""


def ik_down(target_m: np.ndarray, q0: np.ndarray, iterations: int = 300) -> np.ndarray | None:
    """Joint positions (7,) [rad] putting the TCP at `target_m` (3,) pointing down, by damped least squares from
    `q0`; None if it does not get within 1 mm and 0.01 rad."""
    model = panda_arm_model()
    data = model.createData()
    frame = model.getFrameId(TCP_FRAME)
    goal = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.asarray(target_m, float))
    q = q0.copy()
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        error = pin.log6(data.oMf[frame].actInv(goal)).vector
        if np.linalg.norm(error[:3]) < 1e-3 and np.linalg.norm(error[3:]) < 1e-2:
            return q
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
        q = np.clip(q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), error),
                    model.lowerPositionLimit, model.upperPositionLimit)
    return None


def arm_poses(random_count: int, grid_per_axis: int, seed: int = 0) -> dict[str, list[np.ndarray]]:
    """Pose group -> its arm postures (7,) [rad]."""
    sim = SimConfig()
    ws = sim.workspace
    home = np.array(HOME_Q)
    grid = []
    for z in HEIGHTS_M:
        for x in np.linspace(ws.x_min_m, ws.x_max_m, grid_per_axis):
            for y in np.linspace(-ws.y_abs_max_m, ws.y_abs_max_m, grid_per_axis):
                if ws.contains(np.array([x, y, z])):
                    q = ik_down(np.array([x, y, z]), home)
                    if q is not None:
                        grid.append(q)
    model = panda_arm_model()
    rng = np.random.default_rng(seed)
    noisy = [np.clip(home + rng.normal(0.0, 0.3, 7), model.lowerPositionLimit, model.upperPositionLimit)
             for _ in range(random_count)]
    return {"ready posture": [home], "TCP down over the workspace": grid, "ready posture + N(0, 0.3 rad)": noisy}


class PyBulletReference:
    """The arm alone in a PyBullet client, rendered with the simulator's camera code: its segmentation mask."""

    def __init__(self) -> None:
        self.client = pb.connect(pb.DIRECT)
        self.panda = PandaBody(self.client)

    def mask(self, q_rad: np.ndarray, camera: Camera) -> np.ndarray:
        """(H, W) bool: the pixels PyBullet's renderer gives to the arm at `q_rad`."""
        self.panda.reset(q_rad)
        return render_tiny(self.client, camera)[2] == self.panda.body

    def close(self) -> None:
        """Disconnect the client."""
        pb.disconnect(self.client)


def agreement(new: np.ndarray, reference: np.ndarray) -> tuple[float, int]:
    """(IoU, pixels in one mask only) of two (H, W) bool masks (IoU 1 when both are empty)."""
    union = int((new | reference).sum())
    return (float((new & reference).sum()) / union if union else 1.0), int((new ^ reference).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer poses (3 x 3 grid, 5 random)")
    parser.add_argument("--full", action="store_true", help="also compare on the full 1280 x 720 camera")
    args = parser.parse_args()
    groups = arm_poses(5 if args.quick else 30, 3 if args.quick else 5)
    sim = SimConfig()
    cameras = {"policy 128 x 128": sim.camera.policy_camera()}
    if args.full:
        cameras["full 1280 x 720"] = sim.camera.camera()
    reference, rows, worst = PyBulletReference(), [], (1.0, 0)
    walls = {"pinocchio": [], "pybullet": []}
    with RobotSelfFilter(margin_px=0) as self_filter:
        for cam_name, camera in cameras.items():
            for group, poses in groups.items():
                scores, areas = [], []
                for q in poses:
                    t0 = time.perf_counter()
                    new = self_filter.mask(q, camera)
                    t1 = time.perf_counter()
                    ref = reference.mask(q, camera)
                    t2 = time.perf_counter()
                    walls["pinocchio"].append(t1 - t0)
                    walls["pybullet"].append(t2 - t1)
                    scores.append(agreement(new, ref))
                    areas.append(int(ref.sum()))
                iou = np.array([s[0] for s in scores])
                differ = np.array([s[1] for s in scores])
                if cam_name.startswith("policy"):
                    worst = (min(worst[0], float(iou.min())), max(worst[1], int(differ.max())))
                rows.append([cam_name, group, str(len(poses)), f"{np.mean(areas):.0f}", f"{iou.mean():.4f}",
                             f"{iou.min():.4f}", f"{differ.mean():.2f}", str(differ.max())])
    reference.close()
    table("Self-filter mask (Pinocchio meshes) against PyBullet's rendered arm, margin 0",
          ["camera", "poses", "n", "arm px (mean)", "IoU mean", "IoU min", "px differ mean", "px differ max"], rows)
    table("Cost per mask (first one includes nothing cached; the model loads in the constructor)",
          ["renderer", "median ms", "max ms"],
          [[k, f"{1e3 * np.median(v):.1f}", f"{1e3 * max(v):.1f}"] for k, v in walls.items()])
    print(f"RESULT policy_iou_min={worst[0]:.4f} policy_px_differ_max={worst[1]} poses="
          f"{sum(len(p) for p in groups.values())}")


if __name__ == "__main__":
    main()
