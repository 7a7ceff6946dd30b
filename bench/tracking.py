"""Cartesian impedance tracking on the simulated Panda: RMS and max TCP error per path, stiffness and load,
and the controller's step cost. Prints markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/tracking.py [--quick]

Paths start at START_M after a move there from the home pose: a pick-and-place-like transfer (up 0.2 m,
across 0.4 m, down 0.2 m, each rest-to-rest) and a vertical semicircle of radius 0.2 m whose angle follows
the rest-to-rest quintic alpha(t) = pi (10 s^3 - 15 s^4 + 6 s^5), s = t / T, with T = 15 pi r / (8 v) so
that the mid-point speed is v. With cloth, a 16 x 16 cloth's corner is anchored to the TCP first.
Physics at 1 kHz; the error is PyBullet's TCP against the target at the instant the command is computed.

Baselines in the same run, each the full law less one thing (tracking and cost): without the bias term
-Lambda dJ/dt dq (the textbook law J^T(K e + D e' + Lambda a_des)), without any feed-forward, with
franka_ros2's unit-mass damping D = 2 sqrt(K) instead of D_i = 2 sqrt(K_i Lambda_ii), and both of the last
two (franka_ros2's example law). A plain joint PD + gravity compensation for cost only (it needs joint
targets, i.e. inverse kinematics, to track).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/arm_util.py, shared with the tests
from qdp_franka_sim.core.config import ClothParams
from qdp_franka_sim.core.gripper import ArmGripper
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_primitives.core.impedance import (
    CartesianImpedanceController,
    ImpedanceConfig,
    JointLimitError,
    TrackingError,
    panda_arm_model,
)
from qdp_primitives.core.trajectory import Segment, line_segment

from arm_util import ARM_TIME_STEP_S, arm_world, impedance_controller
from report import table  # bench/report.py (the script directory is on sys.path)

DT_S = ARM_TIME_STEP_S
CLOTH = ClothParams(width_m=0.5, length_m=0.5, mass_kg=0.2, stretch_stiffness=30.0, bend_stiffness=5.0,
                    damping=0.03, friction=0.8)
START_M = np.array([0.3, -0.2, 0.15])
LIFT_M, ACROSS_M, ARC_RADIUS_M = 0.2, 0.4, 0.2
CORNER_VERTEX = 0
GRASP_CLEARANCE_M = 0.016
"""TCP height above the cloth corner when it is anchored [m] (keeps the fingertips off the table)."""
SETTLE_S = 0.8
"""Rest at START_M before the path, so that what the approach left behind (slowest without feed-forward)
does not count as path error [s]."""
TARGET_RMS_MM, TARGET_STEP_MS = 2.0, 0.1



# --- paths ------------------------------------------------------------------------------------------
def transfer(start: np.ndarray) -> list[Segment]:
    up = start + [0.0, 0.0, LIFT_M]
    across = up + [0.0, ACROSS_M, 0.0]
    return [line_segment("up", start, up, 1.0), line_segment("across", up, across, 1.5),
            line_segment("down", across, across - [0.0, 0.0, LIFT_M], 1.0)]


def semicircle(start: np.ndarray, radius_m: float, mid_speed_mps: float) -> list[Segment]:
    """Vertical half circle from `start` over the top to start + (2r, 0, 0), rest to rest."""
    period = 15.0 * math.pi * radius_m / (8.0 * mid_speed_mps)
    centre = start + [radius_m, 0.0, 0.0]

    def sample(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = min(max(t / period, 0.0), 1.0)
        alpha = math.pi * (10 * s**3 - 15 * s**4 + 6 * s**5)
        dalpha = math.pi * (30 * s**2 - 60 * s**3 + 30 * s**4) / period
        ddalpha = math.pi * (60 * s - 180 * s**2 + 120 * s**3) / period**2
        c, sn = math.cos(alpha), math.sin(alpha)
        pos = centre + radius_m * np.array([-c, 0.0, sn])
        vel = radius_m * dalpha * np.array([sn, 0.0, c])
        acc = radius_m * (ddalpha * np.array([sn, 0.0, c]) + dalpha**2 * np.array([c, 0.0, -sn]))
        return pos, vel, acc

    return [Segment(f"arc {mid_speed_mps} m/s", period, sample)]


PATHS: dict[str, Callable[[np.ndarray], list[Segment]]] = {
    "transfer": transfer,
    "arc v=0.1": lambda s: semicircle(s, ARC_RADIUS_M, 0.1),
    "arc v=0.3": lambda s: semicircle(s, ARC_RADIUS_M, 0.3),
    "arc v=0.5": lambda s: semicircle(s, ARC_RADIUS_M, 0.5),
}


# --- one run ----------------------------------------------------------------------------------------
@dataclass
class RunResult:
    rms_mm: float
    max_mm: float
    max_rot_deg: float
    step_ms_mean: float
    step_ms_p99: float
    wall_s: float
    abort: str = ""
    states: np.ndarray | None = None
    """(K, 14) joint states [q, dq] seen along the path (for the cost micro-benchmark)."""


class Runner:
    """Drives one world through approach + path with a controller; records error and compute time."""

    def __init__(self, world: ClothWorld, controller: CartesianImpedanceController, R_des: np.ndarray) -> None:
        self.world, self.c, self.R = world, controller, R_des
        self.errors: list[float] = []
        self.rot_errors: list[float] = []
        self.costs: list[float] = []
        self.states: list[np.ndarray] = []

    def follow(self, segment: Segment, record: bool) -> None:
        panda, c, R = self.world.panda, self.c, self.R
        assert panda is not None

        def before_step(i: int) -> None:
            state = panda.joint_state()
            p, v, a = segment.sample(i * DT_S)
            t0 = time.perf_counter()
            tau = c.compute(state.q_rad, state.dq_rad_s, p, v, a, R)
            cost = time.perf_counter() - t0
            panda.apply_torques(tau)
            if record:
                pos, quat = panda.tcp_pose()
                self.errors.append(float(np.linalg.norm(pos - p)))
                R_now = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix()
                self.rot_errors.append(float(np.linalg.norm(pin.log3(R @ R_now.T))))
                self.costs.append(cost)
                self.states.append(np.r_[state.q_rad, state.dq_rad_s])

        self.world.step(max(1, round(segment.duration_s / DT_S)), before_step)


def run(world: ClothWorld, cfg: ImpedanceConfig, path: str, with_cloth: bool) -> RunResult:
    world.reset(CLOTH)
    panda = world.panda
    assert panda is not None
    q0 = panda.joint_state().q_rad
    c = impedance_controller(q0, config=cfg)
    home, R_des = c.tcp_pose(q0)
    runner = Runner(world, c, R_des)
    wall0 = time.perf_counter()
    abort = ""
    try:
        if with_cloth:
            corner = world.vertices()[CORNER_VERTEX] + [0.0, 0.0, GRASP_CLEARANCE_M]
            runner.follow(line_segment("above corner", home, corner + [0.0, 0.0, 0.05], 1.2), False)
            runner.follow(line_segment("to corner", corner + [0.0, 0.0, 0.05], corner, 0.4), False)
            ArmGripper(world).attach(CORNER_VERTEX)
            runner.follow(line_segment("to start", corner, START_M, 1.0), False)
        else:
            runner.follow(line_segment("to start", home, START_M, 1.2), False)
        runner.follow(line_segment("settle", START_M, START_M, SETTLE_S), False)
        for segment in PATHS[path](START_M):
            runner.follow(segment, True)
    except (TrackingError, JointLimitError, ClothExplodedError) as exc:
        abort = f"{type(exc).__name__} at t = {world.time_s:.2f} s"
    wall = time.perf_counter() - wall0
    err = 1e3 * np.array(runner.errors or [np.nan])
    cost = 1e3 * np.array(runner.costs or [np.nan])
    max_rot_deg = float(np.degrees(max(runner.rot_errors or [0.0])))
    return RunResult(float(np.sqrt(np.mean(err**2))), float(err.max()), max_rot_deg, float(cost.mean()),
                     float(np.percentile(cost, 99)), wall, abort, np.array(runner.states) if runner.states else None)


# --- step cost --------------------------------------------------------------------------------------
class JointPdGravity:
    """Baseline: tau = Kp (q_d - q) - Kd dq + g(q), with Pinocchio's gravity (the cheapest model-based law)."""

    def __init__(self, q_des: np.ndarray) -> None:
        self.model = panda_arm_model()
        self.data = self.model.createData()
        self.q_des = q_des.copy()
        self.kp = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
        self.kd = 2.0 * np.sqrt(self.kp)

    def compute(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.kp * (self.q_des - q) - self.kd * dq + pin.computeGeneralizedGravity(self.model, self.data, q)


BASELINES = {
    "no bias term": ImpedanceConfig(bias_acceleration_compensation=False),
    "no feed-forward": ImpedanceConfig(acceleration_feedforward=False, bias_acceleration_compensation=False),
    "unit-mass damping": ImpedanceConfig(mass_scaled_damping=False),
    "unit-mass damping, no feed-forward": ImpedanceConfig(mass_scaled_damping=False, acceleration_feedforward=False,
                                                          bias_acceleration_compensation=False),
}


def step_costs(states: np.ndarray, repeats: int) -> list[list[str]]:
    """Time each controller over recorded (q, dq) states, interleaved batch by batch so that load from other
    processes on the machine hits all alike: mean, p50, p99 and the best batch's mean [ms] per call."""
    q0 = states[0, :7]
    calls: dict[str, Callable[[int, np.ndarray], object]] = {}
    v, a = np.array([0.1, 0.0, 0.0]), np.array([0.5, 0.0, 0.0])
    for name, cfg in (("impedance, full law (this)", ImpedanceConfig()), *BASELINES.items()):
        c = impedance_controller(q0, config=cfg)
        # Targets 1 mm off the TCP of each recorded state: realistic work for the law, no tracking abort.
        targets = [(pose[0] + 0.001, pose[1]) for pose in (c.tcp_pose(s[:7]) for s in states)]
        calls[name] = (lambda i, s, c=c, targets=targets:
                       c.compute(s[:7], s[7:], targets[i][0], v, a, targets[i][1]))
    pd = JointPdGravity(q0)
    calls["joint PD + gravity (baseline)"] = lambda _i, s: pd.compute(s[:7], s[7:])
    times: dict[str, list[np.ndarray]] = {name: [] for name in calls}
    for _ in range(repeats + 1):  # the first round warms caches and is dropped
        for name, call in calls.items():
            batch = np.empty(len(states))
            for i, s in enumerate(states):
                t0 = time.perf_counter()
                call(i, s)
                batch[i] = time.perf_counter() - t0
            times[name].append(1e3 * batch)
    rows = []
    for name, batches in times.items():
        ms = np.concatenate(batches[1:])
        best = min(float(b.mean()) for b in batches[1:])
        rows.append([name, f"{ms.mean():.4f}", f"{np.percentile(ms, 50):.4f}", f"{np.percentile(ms, 99):.4f}",
                     f"{best:.4f}", str(len(ms))])
    return rows


# --- main -------------------------------------------------------------------------------------------
def fmt(r: RunResult) -> list[str]:
    if r.abort and not np.isfinite(r.rms_mm):
        return ["-", "-", "-", "-", "-", f"{r.wall_s:.1f}", r.abort]
    return [f"{r.rms_mm:.3f}", f"{r.max_mm:.3f}", f"{r.max_rot_deg:.3f}", f"{r.step_ms_mean:.4f}",
            f"{r.step_ms_p99:.4f}", f"{r.wall_s:.1f}", r.abort or "ok"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="K = 1500 N/m; transfer and fast arc, with cloth the transfer only (< 1 min)")
    args = parser.parse_args()
    stiffnesses = [1500.0] if args.quick else [500.0, 1500.0, 3000.0]
    paths = ["transfer", "arc v=0.5"] if args.quick else list(PATHS)
    print(f"tracking: {'quick' if args.quick else 'full'} run, physics dt {DT_S * 1e3:.0f} ms, "
          f"rotational stiffness {ImpedanceConfig().rotational_stiffness_nm_per_rad} N m/rad, damping ratio 1 "
          "(mass-scaled), feed-forward Lambda (a_des - dJ/dt dq)")
    free_world, cloth_world = arm_world(4), arm_world(16)
    header = ["path", "K [N/m]", "RMS [mm]", "max [mm]", "max rot [deg]", "step mean [ms]", "step p99 [ms]",
              "wall [s]", "status"]
    results: dict[tuple[str, float, str], RunResult] = {}
    for load, world in (("free", free_world), ("cloth", cloth_world)):
        rows = []
        for k in stiffnesses:
            for path in (paths[:1] if args.quick and load == "cloth" else paths):
                r = run(world, ImpedanceConfig(translational_stiffness_n_per_m=k), path, load == "cloth")
                results[(load, k, path)] = r
                rows.append([path, f"{k:.0f}", *fmt(r)])
        title = ("Free space (token 4 x 4 cloth on the table, out of the way)" if load == "free"
                 else "With cloth (16 x 16, 0.5 m, 0.2 kg, corner anchored to the TCP)")
        table(title, header, rows)
    rows = []
    for name, cfg in BASELINES.items():
        for path in paths:
            r = run(free_world, cfg, path, False)
            results[(name, 1500.0, path)] = r
            rows.append([name, path, "1500", *fmt(r)])
    table("Baselines in free space, K = 1500 N/m: the full law less one part", ["law", *header], rows)
    free_world.close()
    cloth_world.close()

    states = results[("free", 1500.0, "transfer")].states
    assert states is not None
    cost_rows = step_costs(states, 2 if args.quick else 5)
    table("Controller step cost over the recorded free-space transfer states (one call, Python)",
          ["controller", "mean [ms]", "p50 [ms]", "p99 [ms]", "best batch mean [ms]", "calls"], cost_rows)

    ref = results[("free", 1500.0, "transfer")]
    arc = results[("free", 1500.0, "arc v=0.5")]
    cloth = results[("cloth", 1500.0, "transfer")]
    no_bias, no_ff, unit_mass, franka = (results[(name, 1500.0, "transfer")] for name in BASELINES)
    print(f"\nRESULT rms_transfer_free_mm={ref.rms_mm:.3f} max_transfer_free_mm={ref.max_mm:.3f} "
          f"rms_arc05_free_mm={arc.rms_mm:.3f} rms_transfer_cloth_mm={cloth.rms_mm:.3f} "
          f"rms_transfer_free_nobias_mm={no_bias.rms_mm:.3f} rms_transfer_free_noff_mm={no_ff.rms_mm:.3f} "
          f"rms_transfer_free_unitmass_mm={unit_mass.rms_mm:.3f} rms_transfer_free_franka_mm={franka.rms_mm:.3f} "
          f"step_ms_mean={float(cost_rows[0][1]):.4f} step_ms_p99={float(cost_rows[0][3]):.4f} "
          f"step_ms_mean_nobias={float(cost_rows[1][1]):.4f} step_ms_mean_joint_pd={float(cost_rows[-1][1]):.4f} "
          f"target_rms_mm={TARGET_RMS_MM} target_step_ms={TARGET_STEP_MS} "
          f"rms_ok={int(ref.rms_mm <= TARGET_RMS_MM)} step_ok={int(float(cost_rows[0][1]) <= TARGET_STEP_MS)}")


if __name__ == "__main__":
    main()
