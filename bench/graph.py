"""The node graph's speed: the 1 kHz impedance loop closed over DDS against sim_node in lockstep, and in one
arm_container process, against the same loop in-process; image latency at 1280 x 720; one interaction broken down.
Prints markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/graph.py [--quick] [--grid N --grasp-radius-m R]

Loop: the same seeded episode (sim_node's crumple, the bring-up profile: arm at 1 kHz, its cloth grid and grasp
radius unless `--grid` / `--grasp-radius-m` say otherwise: grid 12, radius 3 cm) and the same
primitive, (a) in this process (`PrimitiveRun` driving `ClothWorld` directly, `run_in_world`), (b) over DDS
with only sim_node and primitives_node running, (c) over DDS with the whole bring-up load beside it
(camera_node rendering 1280 x 720 at 2 Hz sim time and recorder_node), (d) both nodes in one arm_container
process, the lockstep passed in memory (the bring-up's default), (e) that with the camera and recorder beside it
(the main job's configuration). Control rate in sim time = control
steps / sim time between the goal's RUNNING and final statuses; wall RTF = that sim time / wall time.
Image latency: a publisher process sends 1280 x 720 bgra8 + 32FC1 pairs converted exactly as camera_node
does, stamped with the wall clock after the render; this process converts them as policy_node does and
takes the time at the end of its callback.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/*_util.py, shared with the tests
from qdp_bringup.core.launch import NodeSpec
from qdp_common.paths import config_dir
from qdp_primitives.ros.goal_client import GoalClient

from graph_util import Proc, graph_env
from report import table

os.environ.update(graph_env((100, 160)))  # localhost DDS, a domain of this bench's own, unbuffered node output

SEED = 3
TARGET_OVERHEAD = 0.25
TARGET_LATENCY_P99_MS = 20.0

_PUBLISHER = r"""
import sys, time
import numpy as np
from qdp_common.dds import ensure_localhost_dds
ensure_localhost_dds()
import rclpy
from sensor_msgs.msg import Image
from qdp_common.ros import qos
from qdp_perception.ros.convert import colour_msg, depth_msg
rclpy.init()
node = rclpy.create_node("latency_publisher")
rgb_pub = node.create_publisher(Image, "rgb/image_raw", qos.SENSOR)
depth_pub = node.create_publisher(Image, "depth_to_rgb/image_raw", qos.SENSOR)
rng = np.random.default_rng(0)
rgb = rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8)
depth = rng.uniform(0.9, 1.1, (720, 1280)).astype(np.float32)
deadline = time.monotonic() + 30
while rgb_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
for i in range(int(sys.argv[1])):
    stamp = time.time_ns()  # the render has just finished
    rgb_pub.publish(colour_msg(rgb, stamp, "rgb_camera_link"))
    depth_pub.publish(depth_msg(depth, stamp, "rgb_camera_link"))
    time.sleep(float(sys.argv[2]))
time.sleep(1.0)
"""


def graph_config(grid: int | None, grasp_radius_m: float | None):  # -> SimConfig
    """sim_node's config under the bring-up profile (config/sim.yaml + config/bringup.yaml), with the cloth grid
    and grasp radius overridden where given."""
    from qdp_franka_sim.core.load import load_profiled_sim_config

    cfg = load_profiled_sim_config()
    physics = dataclasses.replace(cfg.physics, grid_per_edge=grid or cfg.physics.grid_per_edge)
    gripper = dataclasses.replace(cfg.gripper, grasp_radius_m=grasp_radius_m or cfg.gripper.grasp_radius_m)
    return dataclasses.replace(cfg, physics=physics, gripper=gripper)


def make_goal(runner, quick: bool):
    """A pick on the cloth (its vertex farthest from its centre, inside the workspace) moved 0.15 m inwards."""
    from qdp_primitives.core.primitives import PrimitiveGoal

    v = runner.vertices()
    ws = runner.config.workspace
    inside = v[(v[:, 0] > ws.x_min_m + 0.02) & (v[:, 0] < ws.x_max_m - 0.02)
               & (np.abs(v[:, 1]) < ws.y_abs_max_m - 0.02)]
    centre = inside[:, :2].mean(axis=0)
    pick = inside[np.argmax(np.linalg.norm(inside[:, :2] - centre, axis=1))].copy()
    pick[2] = 0.0
    direction = np.r_[centre - pick[:2], 0.0]
    place = pick + 0.15 * direction / np.linalg.norm(direction)
    if quick:
        return PrimitiveGoal("dynamic", pick, place, mid_speed_mps=0.5)
    return PrimitiveGoal("pick_and_place", pick, place, lift_height_m=0.1, duration_s=10.0)


def in_process(goal, cfg) -> dict[str, float]:
    from qdp_franka_sim.core.runner import SimRunner
    from qdp_primitives.core.in_process import run_in_world
    from qdp_primitives.core.load import load_primitives_config
    from qdp_primitives.core.stepper import PrimitiveRun

    from arm_util import impedance_controller

    pcfg = load_primitives_config()
    runner = SimRunner(cfg)
    runner.start_episode(SEED)
    controller = impedance_controller(config=pcfg.impedance)
    t0 = time.perf_counter()
    run = PrimitiveRun(goal, pcfg.primitives, cfg.workspace, controller, runner.joint_state()[0])
    plan_s = time.perf_counter() - t0
    steps0 = runner.world.step_count
    t0 = time.perf_counter()
    stats = run_in_world(run, runner.world, runner.gripper)
    wall = time.perf_counter() - t0
    steps = runner.world.step_count - steps0
    coverage = runner.coverage()
    runner.close()
    return {"wall_s": wall, "steps": steps, "sim_s": steps * 1e-3, "plan_s": plan_s, "failure": stats.failure,
            "resyncs": 0, "settle_steps": run.settle_steps, "coverage": coverage}


def over_dds(goal, sim_cfg, with_observers: bool, tmp: Path, composed: bool = False) -> dict[str, float]:
    """The goal through the graph: sim_node + primitives_node as two processes (lockstep over DDS) or, composed,
    in one arm_container (lockstep in memory); with_observers adds camera_node and recorder_node."""
    from qdp_bringup.core.launch import arm_container_spec

    cfg = config_dir()
    profile = cfg / "bringup.yaml"
    sim_params = (f"seed:={SEED}", f"physics.grid_per_edge:={sim_cfg.physics.grid_per_edge}",
                  f"gripper.grasp_radius_m:={sim_cfg.gripper.grasp_radius_m}")
    if composed:
        specs = [arm_container_spec((cfg / "sim.yaml", cfg / "primitives.yaml", profile), sim_params)]
    else:
        specs = [NodeSpec("sim_node", "qdp_franka_sim", "sim_node", (cfg / "sim.yaml", profile), sim_params),
                 NodeSpec("primitives_node", "qdp_primitives", "primitives_node", (cfg / "primitives.yaml", profile))]
    if with_observers:
        specs += [NodeSpec("camera_node", "qdp_perception", "camera_node", (cfg / "camera.yaml",)),
                  NodeSpec("recorder_node", "qdp_bringup", "recorder_node", (cfg / "recorder.yaml",),
                           (f"bag_path:={tmp / f'bag_{time.time_ns()}'}",))]
    logs = tmp / f"{'composed' if composed else 'dds'}_{with_observers}"
    logs.mkdir()
    procs = [Proc(s, logs, dict(os.environ)) for s in specs]
    try:
        with GoalClient("bench_graph_client") as client:
            client.wait(lambda: client.episodes, "the episode", 120.0)
            client.send(goal, "bench")
            final = client.result("bench", 900.0)
            result = {"state": final.state, "reason": final.reason, "coverage": final.coverage_after}
    finally:
        for p in procs:
            p.stop()
    # primitives_node logs the run's own span: control steps, sim time and wall time from start to end.
    text = procs[0 if composed else 1].output()
    match = re.search(r"(\d+) control steps over ([\d.]+) s of sim time in ([\d.]+) s of wall time, (\d+) resyncs",
                      text)
    if match is None:
        raise RuntimeError(f"primitives_node did not report the run:\n{text[-3000:]}")
    steps, sim_s, wall_s, resyncs = int(match[1]), float(match[2]), float(match[3]), int(match[4])
    return {**result, "steps": steps, "sim_s": sim_s, "wall_s": wall_s, "resyncs": resyncs}


def image_latency(frames: int) -> np.ndarray:
    from sensor_msgs.msg import Image

    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node
    from qdp_perception.ros.convert import depth_array, rgb_array

    latencies: list[float] = []
    pending: dict[str, int] = {}

    def on_image(kind: str, msg: Image) -> None:
        _ = rgb_array(msg) if kind == "rgb" else depth_array(msg)
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        pending[kind] = stamp
        if pending.get("rgb") == pending.get("depth") == stamp:
            latencies.append((time.time_ns() - stamp) / 1e6)

    with private_node("latency_subscriber") as (node, executor):
        node.create_subscription(Image, "rgb/image_raw", lambda m: on_image("rgb", m), qos.SENSOR)
        node.create_subscription(Image, "depth_to_rgb/image_raw", lambda m: on_image("depth", m), qos.SENSOR)
        proc = subprocess.Popen([sys.executable, "-c", _PUBLISHER, str(frames), "0.1"])
        deadline = time.monotonic() + frames * 0.1 + 60
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        proc.wait(timeout=30)
    return np.array(latencies)


def render_and_decide(cfg) -> dict[str, float]:
    from qdp_franka_sim.core.mirror import SceneMirror
    from qdp_franka_sim.core.runner import SimRunner
    from qdp_policy.core.inference import PolicyRunner, write_untrained_checkpoint

    runner = SimRunner(cfg)
    runner.start_episode(SEED)
    mirror = SceneMirror(cfg, render_arm=True)
    camera = cfg.camera.camera()
    t0 = time.perf_counter()
    mirror.update(runner.vertices(), runner.episode.rgba, runner.joint_state()[0])
    update_s = time.perf_counter() - t0
    renders = []
    for _ in range(3):
        t0 = time.perf_counter()
        view = mirror.render(camera)
        renders.append(time.perf_counter() - t0)
    shipped = config_dir().parent / "models" / "qdp_policy.pt"
    path = shipped if shipped.is_file() else write_untrained_checkpoint(Path("/tmp") / "bench_graph_untrained.pt")
    policy = PolicyRunner.from_checkpoint(path, "cpu")
    decides = []
    for _ in range(3):
        t0 = time.perf_counter()
        policy.decide(view.rgb, view.depth_m, camera)
        decides.append(time.perf_counter() - t0)
    runner.close()
    mirror.close()
    return {"render_s": float(np.median(renders)), "mirror_s": update_s, "decide_s": float(np.median(decides)),
            "checkpoint": "shipped" if path == shipped else "untrained"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short dynamic primitive, fewer frames")
    parser.add_argument("--grid", type=int, default=None,
                        help="cloth vertices per edge (default: the bring-up profile's)")
    parser.add_argument("--grasp-radius-m", type=float, default=None,
                        help="grasp radius [m] (default: the bring-up profile's; 0.03 with --grid 12)")
    args = parser.parse_args()
    tmp = Path("/tmp") / f"bench_graph_{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    cfg = graph_config(args.grid, args.grasp_radius_m)
    grid = cfg.physics.grid_per_edge

    from qdp_franka_sim.core.runner import SimRunner

    probe = SimRunner(cfg)
    probe.start_episode(SEED)
    goal = make_goal(probe, args.quick)
    probe.close()
    print(f"goal: {goal.primitive} pick {np.round(goal.pick_m, 3).tolist()} place {np.round(goal.place_m, 3).tolist()}",
          flush=True)

    local = in_process(goal, cfg)
    dds = over_dds(goal, cfg, False, tmp)
    loaded = over_dds(goal, cfg, True, tmp)
    composed = over_dds(goal, cfg, False, tmp, composed=True)
    composed_loaded = over_dds(goal, cfg, True, tmp, composed=True)
    local_ms = 1e3 * local["wall_s"] / local["steps"]
    rows = []
    for name, r in (("in-process (run_in_world)", local), ("DDS lockstep: sim_node + primitives_node", dds),
                    ("DDS lockstep + camera 720p 2 Hz + recorder", loaded),
                    ("arm_container: both nodes, lockstep in memory", composed),
                    ("arm_container + camera + recorder (the main job)", composed_loaded)):
        steps = r["steps"]
        ms = 1e3 * r["wall_s"] / steps
        rate = steps / r["sim_s"] if r["sim_s"] > 0 else float("nan")
        rows.append([name, f"{steps}", f"{r['sim_s']:.2f}", f"{r['wall_s']:.1f}", f"{ms:.3f}", f"{rate:.0f}",
                     f"{r['sim_s'] / r['wall_s']:.3f}", f"{100 * (ms - local_ms) / local_ms:+.0f} %",
                     f"{r['resyncs']}", f"{r['coverage']:.3f}"])
    table(f"Impedance loop at 1 kHz, {goal.primitive}, grid {grid}x{grid}, grasp radius "
          f"{100 * cfg.gripper.grasp_radius_m:g} cm (same episode, same goal)",
          ["loop", "control steps", "sim [s]", "wall [s]", "wall ms/step", "control rate [Hz sim]", "wall RTF",
           "vs in-process", "resyncs", "coverage after"], rows)

    frames = 30 if args.quick else 100
    lat = image_latency(frames)
    table("Image latency, 1280 x 720 bgra8 + 32FC1 pair: camera_node's publish -> policy_node's converted callback",
          ["frames", "p50 [ms]", "p90 [ms]", "p99 [ms]", "max [ms]"],
          [[f"{lat.size}/{frames}", *(f"{np.percentile(lat, q):.1f}" for q in (50, 90, 99)), f"{lat.max():.1f}"]])

    parts = render_and_decide(cfg)
    exec_wall = composed_loaded["wall_s"]
    settle_s = local["settle_steps"] * exec_wall / local["steps"]
    rows = [["decide (PolicyRunner.decide on the 1280 x 720 pair, " + parts["checkpoint"] + " checkpoint)",
             f"{parts['decide_s']:.2f}"],
            ["plan (validate + ruckig segments, PrimitiveRun)", f"{local['plan_s']:.4f}"],
            ["execute (arm_container, full load; settle excluded)", f"{exec_wall - settle_s:.1f}"],
            [f"settle ({local['settle_steps']} steps of hold, same rate)", f"{settle_s:.1f}"],
            ["render (mirror update + 1280 x 720 TinyRenderer, in camera_node)",
             f"{parts['mirror_s'] + parts['render_s']:.2f}"]]
    table("One interaction, broken down (wall seconds)", ["part", "wall [s]"], rows)

    dds_ms = 1e3 * dds["wall_s"] / dds["steps"]
    loaded_ms = 1e3 * loaded["wall_s"] / loaded["steps"]
    composed_ms = 1e3 * composed["wall_s"] / composed["steps"]
    composed_loaded_ms = 1e3 * composed_loaded["wall_s"] / composed_loaded["steps"]
    overhead = (dds_ms - local_ms) / local_ms
    composed_overhead = (composed_ms - local_ms) / local_ms
    p99 = float(np.percentile(lat, 99))
    print(f"\nRESULT primitive={goal.primitive} grid={grid} steps={local['steps']} inproc_ms_per_step={local_ms:.3f} "
          f"dds_ms_per_step={dds_ms:.3f} dds_loaded_ms_per_step={loaded_ms:.3f} dds_overhead={overhead:.2f} "
          f"composed_ms_per_step={composed_ms:.3f} composed_loaded_ms_per_step={composed_loaded_ms:.3f} "
          f"composed_overhead={composed_overhead:.2f} "
          f"control_rate_sim_hz={dds['steps'] / dds['sim_s']:.0f} wall_rtf_dds={dds['sim_s'] / dds['wall_s']:.3f} "
          f"wall_rtf_loaded={loaded['sim_s'] / loaded['wall_s']:.3f} image_p50_ms={np.percentile(lat, 50):.1f} "
          f"image_p99_ms={p99:.1f} decide_s={parts['decide_s']:.2f} render_s={parts['render_s']:.2f} "
          f"overhead_ok={int(overhead <= TARGET_OVERHEAD)} "
          f"composed_overhead_ok={int(composed_overhead <= TARGET_OVERHEAD)} "
          f"latency_ok={int(p99 <= TARGET_LATENCY_P99_MS)}")


if __name__ == "__main__":
    main()
