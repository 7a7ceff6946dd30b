"""External mode against internal mode on the same goals: tracking error, coverage after, and the pose-target
stream's achieved rate over DDS. Prints markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/reference_tracking.py [--quick]

In process (repeatable): each goal from the same start (a fresh 10 x 10 cloth, the arm at home, physics at 1 kHz)
with ArmExecutor in three modes: `internal` (primitives_node's law, torques at 1 kHz: the baseline), `external`
(pose targets at reference.rate_hz with the lead K^-1 (D v + Lambda a), followed by the robot controller's stand-in)
and `external, unled` (the plan itself streamed: what the lead buys). Tracking error: the TCP against the plan
(internal: at every control step; external: at every target, from the joint states by forward kinematics).
Over DDS: the bring-up's robot (arm_container with sim_node and the stand-in) and primitives_node with
`controller:=external` as two processes; the targets' robot-time spacing and wall-time arrival at a subscriber in
this process, and primitives_node's own count (targets per second of robot time, late ones).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/graph_util.py, shared with the tests
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.config import ClothParams, PhysicsConfig, SimConfig
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.executor import ARM_TIME_STEP_S, ArmExecutor
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal
from qdp_primitives.core.reference import EQUILIBRIUM_POSE_TOPIC, ReferenceConfig

from graph_util import Proc, graph_env
from report import table

CLOTH = ClothParams(0.4, 0.4, 0.2, 100.0, 0.15, 0.03, 0.8)
ARM = SimConfig(with_arm=True, physics=PhysicsConfig(grid_per_edge=10, time_step_s=ARM_TIME_STEP_S))
SHORT = dataclasses.replace(PrimitiveConfig(), durations_s=(3.0, 6.0), settle_s=0.3)
MODES = {"internal": ("internal", None), "external": ("external", ReferenceConfig()),
         "external, unled": ("external", ReferenceConfig(lead=False))}


GOALS = [  # (name, primitive, pick vertex or point, place offset or point [m], parameter)
    ("drag 3 s", "drag", 0, (0.15, 0.0), 3.0),
    ("drag 6 s", "drag", 0, (0.2, 0.05), 6.0),
    ("drag 3 s, far corner", "drag", -1, (-0.15, 0.0), 3.0),
    ("pick and place h 0.1", "pick_and_place", -1, (-0.15, -0.1), 0.1),
    ("pick and place h 0.2", "pick_and_place", -1, (-0.2, 0.0), 0.2),
    ("pick and place h 0.3", "pick_and_place", 0, (0.2, 0.1), 0.3),
    ("dynamic 0.2 m/s", "dynamic", (0.45, -0.1), (0.6, -0.1), 0.2),
    ("dynamic 0.3 m/s", "dynamic", (0.5, 0.0), (0.65, 0.0), 0.3),
    ("dynamic 0.5 m/s", "dynamic", (0.5, 0.0), (0.65, 0.0), 0.5),
    ("dynamic 0.5 m/s, y 0.1", "dynamic", (0.5, 0.1), (0.65, 0.1), 0.5),
]
"""Ten goals over the three primitives (the quick run: the first); cloth vertices 0 and -1 are opposite corners."""


def make_goal(world: ClothWorld, primitive: str, pick: int | tuple, place: tuple, value: float) -> PrimitiveGoal:
    if primitive == "dynamic":
        return PrimitiveGoal("dynamic", np.array([*pick, 0.0]), np.array([*place, 0.0]), mid_speed_mps=value)
    corner = world.vertices()[pick].copy()
    target = corner + np.array([*place, 0.0])
    if primitive == "drag":
        return PrimitiveGoal("drag", corner, target, duration_s=value)
    return PrimitiveGoal("pick_and_place", corner, target, lift_height_m=value, duration_s=3.0)


def in_process(quick: bool) -> dict[tuple[str, str], dict]:
    results = {}
    for name, *goal in GOALS[:1] if quick else GOALS:
        for mode, (controller, reference) in MODES.items():
            with ClothWorld(ARM) as world:
                world.reset(CLOTH)
                t0 = time.perf_counter()
                r = ArmExecutor(world, SHORT, Workspace(), controller=controller, reference=reference).run(
                    make_goal(world, *goal))
                results[(name, mode)] = {"rms_mm": 1e3 * r.tracking_rms_m, "max_mm": 1e3 * r.tracking_max_m,
                                         "grasp_mm": 1e3 * r.grasp_tcp_error_m, "coverage": r.coverage_after,
                                         "failure": r.failure or r.home_failure or "ok",
                                         "wall_s": time.perf_counter() - t0}
    return results


def over_dds(quick: bool, tmp: Path) -> dict[str, float]:
    """One dynamic goal (and in the full run a drag) through the external-mode graph; the stream's statistics."""
    from geometry_msgs.msg import PoseStamped

    from qdp_bringup.core.launch import NodeSpec, arm_container_spec
    from qdp_common.paths import config_dir
    from qdp_common.ros import qos
    from qdp_primitives.ros.goal_client import GoalClient

    env = graph_env()
    cfg = config_dir()
    specs = [arm_container_spec((cfg / "sim.yaml", cfg / "bringup.yaml"), ("seed:=3",), controller="external"),
             NodeSpec("primitives_node", "qdp_primitives", "primitives_node", (cfg / "primitives.yaml",
                                                                                cfg / "bringup.yaml"),
                      ("controller:=external",))]
    procs = [Proc(s, tmp, env) for s in specs]
    sent = [PrimitiveGoal("dynamic", np.array([0.5, 0.0, 0.0]), np.array([0.65, 0.0, 0.0]), mid_speed_mps=0.3)]
    if not quick:
        sent.append(PrimitiveGoal("drag", np.array([0.45, 0.1, 0.0]), np.array([0.6, 0.1, 0.0]), duration_s=10.0))
    arrivals = []
    try:
        with GoalClient("bench_reference_client") as client:
            client.node.create_subscription(PoseStamped, EQUILIBRIUM_POSE_TOPIC, lambda m: arrivals.append(
                (time.monotonic(), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), qos.SENSOR)
            client.wait(lambda: client.episodes, "the sim's first episode state", 180.0)
            finals = []
            for i, goal in enumerate(sent):
                client.send(goal, f"bench-{i}")
                finals.append(client.result(f"bench-{i}", 900.0))
    finally:
        for p in procs:
            p.stop()
    text = (tmp / "primitives_node.log").read_text()
    counts = [(int(m[1]), float(m[2]), int(m[3])) for m in
              re.finditer(r"(\d+) pose targets at ([\d.]+) Hz of robot time, (\d+) late", text)]
    if len(counts) != len(sent) or len(arrivals) < 10:
        raise RuntimeError(f"primitives_node did not report every goal:\n{text[-3000:]}")
    wall, stamps = np.array(arrivals).T
    gaps = np.diff(stamps) / 1e6
    gaps = gaps[gaps < 100.0]  # between goals the stream pauses
    wall_gaps = np.diff(wall)[np.diff(stamps) / 1e6 < 100.0] * 1e3
    return {"rate_hz": float(np.mean([c[1] for c in counts])), "late": sum(c[2] for c in counts),
            "targets": sum(c[0] for c in counts), "gap_mean_ms": float(gaps.mean()),
            "gap_p99_ms": float(np.percentile(gaps, 99)), "gap_max_ms": float(gaps.max()),
            "wall_p50_ms": float(np.median(wall_gaps)), "wall_p99_ms": float(np.percentile(wall_gaps, 99)),
            "succeeded": sum(f.state == 3 for f in finals), "goals": len(sent),
            "rms_mm": float(np.mean([1e3 * f.tracking_rms_m for f in finals])),
            "failures": "; ".join(f.reason[:80] for f in finals if f.state != 3) or "none"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="one goal in process, one over DDS (minutes)")
    args = parser.parse_args()
    ref = ReferenceConfig()
    print(f"reference_tracking: {'quick' if args.quick else 'full'} run, stream {ref.rate_hz:g} Hz, controller "
          f"K = {ref.stiffness_n_per_m:g} N/m, zeta {ref.damping_ratio:g}, mass-scaled damping "
          f"{ref.mass_scaled_damping}; machine: {os.cpu_count()} CPUs (load {os.getloadavg()[0]:.1f})")
    results = in_process(args.quick)
    rows = []
    for (name, mode), r in results.items():
        gap = abs(r["coverage"] - results[(name, "internal")]["coverage"])
        rows.append([name, mode, f"{r['rms_mm']:.2f}", f"{r['max_mm']:.2f}", f"{r['grasp_mm']:.2f}",
                     f"{r['coverage']:.4f}", f"{100 * gap:.2f}", f"{r['wall_s']:.1f}", r["failure"][:60]])
    table("In process, the same goals from the same starts (internal is the baseline)",
          ["goal", "mode", "RMS [mm]", "max [mm]", "grasp TCP [mm]", "coverage after", "|d coverage| [pp]",
           "wall [s]", "status"], rows)
    names = sorted({n for n, _m in results})
    gap = [abs(results[(n, "external")]["coverage"] - results[(n, "internal")]["coverage"]) for n in names]
    rms = {mode: float(np.mean([results[(n, mode)]["rms_mm"] for n in names])) for mode in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        dds = over_dds(args.quick, Path(tmp))
    table("Over DDS: the stream from primitives_node (own process) to the stand-in in arm_container",
          ["goals (succeeded)", "targets", "rate [Hz robot time]", "late", "spacing mean / p99 / max [ms robot]",
           "arrival p50 / p99 [ms wall]", "tracking RMS [mm]", "failures"],
          [[f"{dds['goals']} ({dds['succeeded']})", str(dds["targets"]), f"{dds['rate_hz']:.1f}", str(dds["late"]),
            f"{dds['gap_mean_ms']:.2f} / {dds['gap_p99_ms']:.2f} / {dds['gap_max_ms']:.2f}",
            f"{dds['wall_p50_ms']:.2f} / {dds['wall_p99_ms']:.2f}", f"{dds['rms_mm']:.2f}", dds["failures"]]])
    print(f"\nRESULT goals={len(names)} rms_internal_mm={rms['internal']:.3f} rms_external_mm={rms['external']:.3f} "
          f"rms_external_unled_mm={rms['external, unled']:.3f} coverage_gap_mean_pp={100 * np.mean(gap):.3f} "
          f"coverage_gap_max_pp={100 * np.max(gap):.3f} stream_rate_hz={dds['rate_hz']:.2f} "
          f"stream_late={dds['late']} stream_gap_p99_ms={dds['gap_p99_ms']:.3f} "
          f"dds_succeeded={dds['succeeded']}/{dds['goals']} coverage_ok={int(np.mean(gap) <= 0.02)}")


if __name__ == "__main__":
    main()
