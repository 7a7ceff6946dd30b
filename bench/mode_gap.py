"""Fast gripper against the Panda under impedance control, on the same starts and the same actions.

What is learnt with the fast gripper (training: kinematic TCP, physics at the training time step) must hold
for the arm (full system: Cartesian impedance control at 1 kHz, the cloth anchored to the hand, the hand
colliding with the cloth). The arm runs each goal as primitives_node does (ArmExecutor drives its
`PrimitiveRun`: the primitive, the joint-space move home, the settling), so the arm's coverage is measured
at the ready posture, as the policy sees the next image. For each seeded crumpled cloth and primitive, the
scripted corner rule picks the action; both modes execute it from the same start, crumpled in place in each
world with the fast gripper's physics step (`tasks.crumple_fresh`: bit for bit the same cloth, with its flat
rest shape; a cloth restored from a task file would take its folds as its rest shape), anew for every run.
Prints per-primitive coverage after the action in both modes and their difference; last line
`RESULT key=value ...` (target: |mean gap| <= 5 pp).

    .venv/bin/python bench/mode_gap.py [--quick] [--cloths N]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/arm_util.py, shared with the tests
from qdp_franka_sim.core.config import SimConfig
from qdp_franka_sim.core.scripted import scripted_corner_action
from qdp_franka_sim.core.tasks import crumple_fresh
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_primitives.core.executor import ARM_TIME_STEP_S, ArmExecutor, FastExecutor
from qdp_primitives.core.primitives import GoalError, PrimitiveConfig, PrimitiveGoal

from arm_util import arm_sim_config

TARGET_PP = 5.0
ACTIONS = {
    "pick_and_place": {"lift_height_m": 0.2, "duration_s": 10.0},
    "drag": {"duration_s": 10.0},
    "dynamic": {"mid_speed_mps": 0.2},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 cloths, pick-and-place only")
    parser.add_argument("--cloths", type=int, default=None, help="number of crumpled cloths (default 8)")
    args = parser.parse_args()
    count = args.cloths or (2 if args.quick else 8)
    primitives = ["pick_and_place"] if args.quick else list(ACTIONS)
    fast_cfg = SimConfig()
    arm_cfg = arm_sim_config(fast_cfg.physics.grid_per_edge, fast_cfg)
    prim = PrimitiveConfig()
    start = time.perf_counter()
    ranges = dataclasses.replace(fast_cfg.cloth, size_preset="normal")
    crumple_dt = fast_cfg.physics.time_step_s
    print(f"mode_gap: {count} crumpled cloths; fast gripper at dt {fast_cfg.physics.time_step_s * 1e3:.0f} ms vs "
          f"arm at {ARM_TIME_STEP_S * 1e3:.0f} ms (grid {fast_cfg.physics.grid_per_edge}^2)", flush=True)
    rows = []
    gaps: dict[str, list[float]] = {p: [] for p in primitives}
    walls = {"fast": 0.0, "arm": 0.0}
    with ClothWorld(fast_cfg) as fast_world, ClothWorld(arm_cfg) as arm_world:
        for i in range(count):
            for primitive in primitives:
                outcome = {}
                try:
                    for mode, world in (("fast", fast_world), ("arm", arm_world)):
                        crumple_fresh(world, np.random.default_rng([5151, i]), ranges, time_step_s=crumple_dt)
                        pick, place = scripted_corner_action(world)
                        executor = (FastExecutor if mode == "fast" else ArmExecutor)(world, prim, fast_cfg.workspace)
                        result = executor.run(PrimitiveGoal(primitive, pick, place, **ACTIONS[primitive]))
                        outcome[mode] = result
                        walls[mode] += result.wall_s
                except (ClothExplodedError, GoalError) as exc:
                    print(f"  cloth {i} {primitive}: skipped: {exc}")
                    continue
                fast, arm = outcome["fast"], outcome["arm"]
                if fast.coverage_before != arm.coverage_before:  # crumple_fresh promises the same cloth
                    raise RuntimeError(f"cloth {i}: the two worlds start apart (coverage {fast.coverage_before} "
                                       f"against {arm.coverage_before})")
                gap = 100.0 * (arm.coverage_after - fast.coverage_after)
                gaps[primitive].append(gap)
                rows.append([str(i), primitive, f"{fast.coverage_before:.3f}", f"{fast.coverage_after:.3f}",
                             f"{arm.coverage_after:.3f}", f"{gap:+.1f}", f"{arm.tracking_rms_m * 1e3:.2f}",
                             f"{arm.tracking_max_m * 1e3:.2f}", arm.failure or "-",
                             f"{fast.wall_s:.0f} / {arm.wall_s:.0f}"])
                print(f"  cloth {i} {primitive}: fast {fast.coverage_after:.3f} arm {arm.coverage_after:.3f} "
                      f"({time.perf_counter() - start:.0f} s)", flush=True)
    print("\n| cloth | primitive | start | fast after | arm after | gap [pp] | arm RMS [mm] | arm max [mm] "
          "| arm failure | wall s fast / arm |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print("\n| primitive | mean gap arm - fast [pp] | mean |gap| [pp] | runs |")
    print("|---|---|---|---|")
    for primitive, g in gaps.items():
        print(f"| {primitive} | {np.mean(g):+.1f} | {np.mean(np.abs(g)):.1f} | {len(g)} |")
    all_gaps = np.concatenate([np.array(g) for g in gaps.values()])
    print(f"\nwall time {time.perf_counter() - start:.0f} s (primitives: fast {walls['fast']:.0f} s, "
          f"arm {walls['arm']:.0f} s)")
    print(f"RESULT mean_gap_pp={np.mean(all_gaps):+.2f} mean_abs_gap_pp={np.mean(np.abs(all_gaps)):.2f} "
          f"target_pp={TARGET_PP} runs={all_gaps.size}")


if __name__ == "__main__":
    main()
