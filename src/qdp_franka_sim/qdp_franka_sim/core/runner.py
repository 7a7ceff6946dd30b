"""The simulated robot as sim_node runs it: episodes, torque-or-brake stepping, the grasp, the state out.

ROS-free; `qdp_franka_sim.ros.sim_node` wraps it. Sim time is an integer count of nanoseconds
(`time_ns`), so the lockstep protocol can compare stamps exactly.

Episode: the cloth is drawn and crumpled with the episode's seed in the arm world before the arm is added
(`tasks.crumple_fresh`, as training's and the task files' cloths are, redrawing cloths that leave the table
or the robot's reach), then the Panda is added at its ready posture, braked. The cloth is not crumpled in a second
world and laid in by its vertex positions: PyBullet would take those as the springs' rest shape and the cloth would
keep its folds (ClothWorld.set_vertices).

Each step either applies a torque command (the brakes are released) or, with none, holds the arm with its
brakes (position motors at the posture where the commands stopped): the arm never runs on stale torques.

The hand answers franka_gripper's three actions (`hand_grasp`, `hand_move`, `hand_homing`), checked as libfranka
checks a Franka Hand's commands (width within [0, HAND_MAX_WIDTH_M], a positive speed, a force up to
HAND_MAX_FORCE_N). The simulated fingers stay at the pinch (FINGER_OPEN_M each) and the cloth hangs from an anchor:
a grasp attaches the vertex nearest the TCP within the grasp radius (success) or misses it (the nearest vertex and
its distance are the error); a move to the pinch width or wider and homing release it. Each answers at once, in
sim time nothing moves meanwhile.
"""

from __future__ import annotations

import dataclasses
import math
import uuid
from dataclasses import dataclass

import numpy as np

from qdp_common.core.robot import FINGER_OPEN_M
from qdp_common.fields import bounded, check_bounds
from qdp_franka_sim.core.config import SimConfig
from qdp_franka_sim.core.gripper import ArmGripper, GraspResult
from qdp_franka_sim.core.tasks import crumple_fresh
from qdp_franka_sim.core.world import ClothWorld


@dataclass(frozen=True)
class SimNodeConfig:
    """How sim_node runs the simulation (under `node.` in its parameters; the rest is SimConfig)."""

    lockstep: bool = True
    """True: one physics step per torque command stamped with the current sim time (deterministic, as fast
    as the controller answers); False: free-running at `real_time_factor`, the latest command applied."""
    command_timeout_s: float = bounded(0.05, 0.001, 10.0)
    """Wall time without a valid torque command after which the arm is braked and sim time runs on by itself [s]."""
    real_time_factor: float = bounded(1.0, 0.01, 100.0)
    """Upper bound on sim time per wall time while no controller drives the lockstep (idle) and when
    free-running [-]; the physics may be slower than this."""
    tick_s: float = bounded(0.01, 0.001, 0.5)
    """Wall period of the timer that advances sim time while idle or free-running [s]."""
    clock_period_s: float = bounded(0.01, 0.001, 1.0)
    """Sim time between /clock messages [s] (every node's sim-time timers tick at this resolution)."""
    joint_state_period_s: float = bounded(0.01, 0.001, 10.0)
    """Sim time between `joint_states` messages for observers [s] (the controller's `control/joint_state`
    comes every step)."""
    cloth_state_period_s: float = bounded(0.1, 0.001, 10.0)
    """Sim time between cloth state (point cloud) messages, which the camera renders from [s]."""
    episode_period_s: float = bounded(0.5, 0.01, 60.0)
    """Sim time between episode state messages carrying the ground-truth coverage [s]."""
    start_episode: bool = True
    """Start an episode with `seed` at start-up (else only when the reset_episode service is called)."""

    def __post_init__(self) -> None:
        check_bounds(self, "node.")


HAND_MAX_WIDTH_M = 0.08
"""The Franka Hand's widest opening [m]."""
HAND_MAX_FORCE_N = 70.0
"""The Franka Hand's continuous grasp force [N]."""
PINCH_WIDTH_M = 2 * FINGER_OPEN_M
"""The simulated hand's width [m]: its fingers stay at the pinch, the cloth hangs from an anchor."""


@dataclass(frozen=True)
class HandAnswer:
    """The outcome of a franka_gripper command, as its action result gives it."""

    success: bool
    error: str
    """Why it failed ("" on success)."""
    width_m: float = PINCH_WIDTH_M
    """The fingers' width afterwards [m]."""


def hand_command_error(width_m: float, speed_mps: float, force_n: float = 0.0) -> str:
    """Why a Franka Hand would refuse the command ("" if it takes it)."""
    if not 0.0 <= width_m <= HAND_MAX_WIDTH_M:
        return f"width {width_m} m outside the hand's [0, {HAND_MAX_WIDTH_M}] m"
    if not speed_mps > 0.0:
        return f"speed {speed_mps} m/s must be positive"
    if not 0.0 <= force_n <= HAND_MAX_FORCE_N:
        return f"force {force_n} N outside the hand's [0, {HAND_MAX_FORCE_N}] N"
    return ""


@dataclass(frozen=True)
class EpisodeInfo:
    """The episode in progress."""

    episode_id: str
    seed: int
    initial_coverage: float
    cloth_width_m: float
    cloth_length_m: float
    rgba: tuple[float, float, float, float]


class SimRunner:
    """Owns the arm world, its gripper and sim time; one `step` per physics step."""

    def __init__(self, config: SimConfig) -> None:
        if not config.with_arm:
            raise ValueError("sim_node simulates the Panda: set with_arm: true (the fast gripper is for training)")
        self.config = config
        self.dt_ns = round(config.physics.time_step_s * 1e9)
        self.world = ClothWorld(config)
        self.gripper: ArmGripper | None = None
        self.episode: EpisodeInfo | None = None
        self.last_torque_nm = np.zeros(7)
        self._base_ns = 0

    def close(self) -> None:
        """Free the PyBullet client."""
        self.world.close()

    # --- episode ---------------------------------------------------------------------------------------
    def start_episode(self, seed: int) -> EpisodeInfo:
        """Draw and crumple a cloth with `seed` in the arm world (before the arm is added), arm at home, braked."""
        ranges = dataclasses.replace(self.config.cloth, width_m=None, length_m=None)
        self._base_ns = self.time_ns  # sim time never runs backwards, across episodes too
        cloth, _steps = crumple_fresh(self.world, np.random.default_rng(seed), ranges)
        assert self.world.panda is not None
        self.world.panda.brake()
        self.gripper = ArmGripper(self.world)
        self.last_torque_nm = np.zeros(7)
        self.episode = EpisodeInfo(f"s{seed}-{uuid.uuid4().hex[:6]}", seed, self.world.coverage(), cloth.width_m,
                                   cloth.length_m, cloth.rgba)
        return self.episode

    # --- stepping ---------------------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        """Sim time since the runner started [ns] (monotonic over episodes)."""
        return self._base_ns + self.world.step_count * self.dt_ns

    def step(self, torque_nm: np.ndarray | None) -> None:
        """Advance one physics step applying `torque_nm` (7,) [N m], or braked when None."""
        panda = self._panda()
        if torque_nm is None:
            if not panda.braked:
                panda.brake()
            self.last_torque_nm = np.zeros(7)
        else:
            panda.apply_torques(torque_nm)
            self.last_torque_nm = np.asarray(torque_nm, dtype=float).copy()
        self.world.step(1)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(7,) joint positions [rad] and velocities [rad/s] now."""
        js = self._panda().joint_state()
        return js.q_rad, js.dq_rad_s

    @property
    def braked(self) -> bool:
        """True while the brakes hold the arm (no torque command applied in the last step)."""
        return self._panda().braked

    # --- gripper -------------------------------------------------------------------------------------------
    def grasp(self) -> GraspResult:
        """Close the gripper: attach the cloth vertex nearest the TCP if within the grasp radius."""
        if self.gripper is None:
            raise RuntimeError("no episode: start one before grasping")
        if self.gripper.is_holding:
            return GraspResult(True, int(self.gripper.held_vertex or 0), 0.0)
        return self.gripper.grasp()

    def release(self) -> None:
        """Open the gripper (no-op when nothing is held)."""
        if self.gripper is not None:
            self.gripper.release()

    def hand_grasp(self, width_m: float, speed_mps: float, force_n: float) -> HandAnswer:
        """franka_gripper's grasp: close on the cloth (the goal's epsilon is not checked: the fingers stay at the
        pinch, the anchor decides)."""
        error = self._hand_error(width_m, speed_mps, force_n)
        if error:
            return HandAnswer(False, error)
        result = self.grasp()
        if result.success:
            return HandAnswer(True, "")
        return HandAnswer(False, f"missed: nearest cloth vertex {result.vertex_id} at {result.distance_m * 1e3:.1f} "
                                 f"mm, beyond the grasp radius {self.config.gripper.grasp_radius_m * 1e3:.0f} mm")

    def hand_move(self, width_m: float, speed_mps: float) -> HandAnswer:
        """franka_gripper's move: to the pinch width or wider it opens the hand (releases the cloth)."""
        error = self._hand_error(width_m, speed_mps)
        if not error and width_m < PINCH_WIDTH_M:
            error = (f"width {width_m} m: the simulated hand only opens ({PINCH_WIDTH_M} m to {HAND_MAX_WIDTH_M} m); "
                     "it closes with the grasp action")
        if error:
            return HandAnswer(False, error)
        self.release()
        return HandAnswer(True, "")

    def hand_homing(self) -> HandAnswer:
        """franka_gripper's homing: the hand opens (releases the cloth)."""
        error = self._hand_error(0.0, 1.0)
        if error:
            return HandAnswer(False, error)
        self.release()
        return HandAnswer(True, "")

    def _hand_error(self, width_m: float, speed_mps: float, force_n: float = 0.0) -> str:
        if self.gripper is None:
            return "no episode running: start one (reset_episode) before commanding the hand"
        return hand_command_error(width_m, speed_mps, force_n)

    # --- state out ---------------------------------------------------------------------------------------
    def coverage(self) -> float:
        """Ground-truth coverage of the cloth now (0..1)."""
        return self.world.coverage()

    def vertices(self) -> np.ndarray:
        """(N*N, 3) float64 cloth vertex positions [m]."""
        return self.world.vertices()

    def _panda(self):  # -> PandaBody
        if self.world.panda is None or self.episode is None:
            raise RuntimeError("no episode: start one first (SimRunner.start_episode)")
        return self.world.panda


def ticks(period_s: float, dt_ns: int) -> int:
    """Physics steps per `period_s` of sim time (at least 1)."""
    return max(1, math.floor(period_s * 1e9 / dt_ns + 0.5))
