"""Coverage from the camera against the sim's ground truth, over the states of an evaluation. The camera's is what
policy_node decides on (qdp_perception.core.camera_coverage.observation_coverage: the policy's view, its depth-based
cloth mask, each pixel's footprint, over the flat area); the ground truth is the mesh's (ClothWorld.coverage).
States: qdp_evaluate's seeded crumpled cloths and the state after each move the shipped policy makes on them
(no stop rule: every move of the budget). Prints markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/camera_coverage.py [--quick] [--arm] [--checkpoint PATH]

`--arm`: also the arm's world at the crumpled starts (the arm at its ready posture, in view), the camera's coverage
with the self-filter (the arm shown as bare table, as policy_node does) and without it. Difference = camera -
ground truth, in percentage points of the flat area.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from qdp_common.paths import repo_root
from qdp_perception.core.camera_coverage import observation_coverage
from qdp_perception.core.cloth_view import mask_robot, policy_view
from qdp_policy.core.env import ClothEnv, EpisodeFailed
from qdp_policy.core.eval_methods import make_actor
from qdp_policy.core.evaluation import EVAL_SETS, episode_start
from qdp_policy.core.mvp import NoValidAction
from qdp_policy.core.train_config import load_train_config
from qdp_primitives.core.executor import ARM_TIME_STEP_S

from report import table

BANDS = ((0.0, 0.5), (0.5, 0.8), (0.8, 0.95), (0.95, 2.0))
"""Ground-truth coverage bands of the second table: the target stop (0.95) judges the top ones."""


def set_sim(sim, cloth_set: str):
    """`sim` with the size preset of evaluation set `cloth_set` (mixed: the start picks it per cloth)."""
    preset, _seed = EVAL_SETS[cloth_set]
    return sim if preset == "mixed" else dataclasses.replace(sim, cloth=dataclasses.replace(sim.cloth,
                                                                                           size_preset=preset))


def episode_states(env: ClothEnv, act, cloth_set: str, index: int, moves: int) -> list[tuple[float, float]]:
    """(camera, ground truth) coverage of the start and after each move, as qdp_evaluate seeds and runs the
    episode (its cloth, its rng streams)."""
    seed = EVAL_SETS[cloth_set][1] * 1000 + index
    obs = env.reset(np.random.default_rng(seed), start=episode_start(cloth_set, index))
    act_rng = np.random.default_rng(seed + 1)
    states = []
    for k in range(moves + 1):
        states.append((observation_coverage(obs, env.world.cloth_params.flat_area_m2), env.coverage()))
        if k == moves:
            break
        try:
            goal, _theta, _q = act(obs, env, act_rng)
            obs, _reward, _info = env.step(goal)
        except (EpisodeFailed, NoValidAction) as exc:
            print(f"[bench] {cloth_set} {index}: episode ended after {k} moves ({exc})", flush=True)
            break
    return states


def arm_starts(cfg, sim, cloth_set: str, count: int) -> list[tuple[float, float, float]]:
    """(camera with the self-filter, camera without it, ground truth) at the crumpled starts of the arm's world."""
    arm_sim = dataclasses.replace(set_sim(sim, cloth_set), with_arm=True, physics=dataclasses.replace(
        sim.physics, time_step_s=ARM_TIME_STEP_S))
    rows = []
    with ClothEnv(arm_sim, cfg.primitives(), cfg.net.image_side_px, crumple_time_step_s=sim.physics.time_step_s) as env:
        for i in range(count):
            seed = EVAL_SETS[cloth_set][1] * 1000 + i
            env.reset(np.random.default_rng(seed), start=episode_start(cloth_set, i))
            view = env.world.render(env.camera)
            raw = policy_view(view.rgb, view.depth_m, env.camera, cfg.net.image_side_px, arm_sim.workspace)
            filtered = mask_robot(raw, env.self_filter.mask(env.world.panda.joint_state().q_rad, raw.camera))
            area = env.world.cloth_params.flat_area_m2
            rows.append((observation_coverage(filtered, area), observation_coverage(raw, area), env.coverage()))
    return rows


def stats_row(label: str, diff_pp: np.ndarray, truth: np.ndarray) -> list[str]:
    if diff_pp.size == 0:
        return [label, "0", "-", "-", "-", "-"]
    return [label, str(diff_pp.size), f"{truth.mean():.3f}", f"{np.abs(diff_pp).mean():.2f}",
            f"{np.abs(diff_pp).max():.2f}", f"{diff_pp.mean():+.2f}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 normal cloths, 2 moves each (a correctness run)")
    parser.add_argument("--arm", action="store_true", help="also the arm's world at the crumpled starts")
    parser.add_argument("--checkpoint", type=Path, default=None, help="the policy making the moves "
                        "(default models/qdp_policy.pt)")
    args = parser.parse_args()
    checkpoint = args.checkpoint or repo_root() / "models" / "qdp_policy.pt"
    plan = {"normal": (2, 2)} if args.quick else {"normal": (20, 10), "mixed": (10, 10)}
    cfg = load_train_config()
    sim, prims = cfg.sim_config(), cfg.primitives()
    act, _spec = make_actor("qdp", str(checkpoint), None, cfg.action.spec(prims), sim.workspace)
    states: dict[str, np.ndarray] = {}
    for cloth_set, (count, moves) in plan.items():
        with ClothEnv(set_sim(sim, cloth_set), prims, cfg.net.image_side_px, moves) as env:
            states[cloth_set] = np.array([s for i in range(count) for s in episode_states(env, act, cloth_set, i,
                                                                                         moves)])
    every = np.concatenate(list(states.values()))
    diff = 100 * (every[:, 0] - every[:, 1])
    table(f"Camera coverage - ground truth [pp], fast gripper, moves of {checkpoint.name}",
          ["states", "n", "truth mean", "mean |diff|", "max |diff|", "mean diff"],
          [*(stats_row(f"{k} ({plan[k][0]} cloths)", 100 * (v[:, 0] - v[:, 1]), v[:, 1]) for k, v in states.items()),
           stats_row("all", diff, every[:, 1])])
    bands = [(f"[{lo:.2f}, {hi:.2f})" if hi < 2 else f">= {lo:.2f}", (every[:, 1] >= lo) & (every[:, 1] < hi))
             for lo, hi in BANDS]
    table("By ground-truth coverage", ["truth in", "n", "truth mean", "mean |diff|", "max |diff|", "mean diff"],
          [stats_row(label, diff[band], every[band, 1]) for label, band in bands])
    result = f"RESULT states={len(every)} mean_abs_pp={np.abs(diff).mean():.2f} max_abs_pp={np.abs(diff).max():.2f}"
    if args.arm:
        arm = np.array(arm_starts(cfg, sim, "normal", 2 if args.quick else 10))
        with_f, without = 100 * (arm[:, 0] - arm[:, 2]), 100 * (arm[:, 1] - arm[:, 2])
        table("The arm's world at the crumpled starts (arm at the ready posture)",
              ["camera", "n", "truth mean", "mean |diff|", "max |diff|", "mean diff"],
              [stats_row("self-filter on", with_f, arm[:, 2]), stats_row("self-filter off", without, arm[:, 2])])
        result += (f" arm_mean_abs_pp={np.abs(with_f).mean():.2f}"
                   f" arm_unfiltered_mean_abs_pp={np.abs(without).mean():.2f}")
    print(f"\n{result}")


if __name__ == "__main__":
    main()
