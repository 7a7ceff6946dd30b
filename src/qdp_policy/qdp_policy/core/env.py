"""The unfolding environment for training and evaluation: the sim core driven in-process, no ROS.

An episode starts from a seeded cloth (a task set's state, or fresh: crumpled, or flat with one corner folded
over it, of the sim's size preset or the `Start`'s), each step executes one
primitive goal with the fast gripper (or the arm) and renders the policy's top view; the reward is
C(s') / C_max, the coverage after the step over the flat cloth's area.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from qdp_franka_sim.core.config import SIZE_PRESETS, SimConfig
from qdp_franka_sim.core.tasks import CrumpleFailed, Task, crumple_fresh, restore
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_perception.core.cloth_view import Observation, mask_robot, policy_view
from qdp_perception.core.self_filter import RobotSelfFilter
from qdp_policy.core.parameter_runs import FOLD_KINDS, fold_fresh
from qdp_primitives.core.executor import ArmExecutor, ExecutionResult, FastExecutor
from qdp_primitives.core.primitives import GoalError, PrimitiveConfig, PrimitiveGoal, goal_problem

MAX_CRUMPLE_REDRAWS = 10


class EpisodeFailed(RuntimeError):
    """The cloth exploded or fell off the table; the episode cannot go on (the message says how)."""


@dataclass(frozen=True)
class Start:
    """How a fresh episode's cloth starts: its size preset (None: the sim config's own, with its width and length
    overrides) and its shape (`fold` None: crumpled; one of parameter_runs.FOLD_KINDS: flat with one corner
    folded over it in the world, so its rest shape stays flat)."""

    preset: str | None = None
    fold: str | None = None

    def __post_init__(self) -> None:
        if self.preset is not None and self.preset not in SIZE_PRESETS:
            raise ValueError(f"start preset {self.preset!r} is unknown; allowed: {sorted(SIZE_PRESETS)}")
        if self.fold is not None and self.fold not in FOLD_KINDS:
            raise ValueError(f"start fold {self.fold!r} is unknown; allowed: {list(FOLD_KINDS)} (or none: crumpled)")


@dataclass(frozen=True)
class StepInfo:
    coverage_before: float
    coverage_after: float
    grasp_success: bool
    rejected: str | None = None
    """Why the goal was rejected (nothing moved), None if it ran."""
    sim_s: float = 0.0
    wall_s: float = 0.0
    phase_wall_s: dict[str, float] = field(default_factory=dict)
    grasp_distance_m: float = float("nan")
    """TCP to the nearest cloth vertex when the gripper closed [m] (NaN: it never closed)."""
    grasp_tcp_error_m: float = float("nan")
    """TCP to the planned grasp point when the gripper closed [m] (0 with the fast gripper)."""
    release_error_m: float = float("nan")
    """Held vertex to the planned release point in the table plane when let go [m] (NaN: nothing held)."""
    tracking_rms_m: float = 0.0
    """RMS TCP tracking error over the primitive (arm mode; 0 with the fast gripper) [m]."""
    tracking_max_m: float = 0.0
    failure: str | None = None
    """Why the primitive was aborted part-way (arm mode: tracking error, joint limit), None if it ran through."""
    home_failure: str | None = None
    """Why the move home after the primitive stopped (arm mode), None if it got there (or had none)."""


class ClothEnv:
    """One ClothWorld plus an executor; `reset` then `step` up to `episode_steps` times."""

    def __init__(self, sim: SimConfig, primitives: PrimitiveConfig, side_px: int, episode_steps: int = 10,
                 crumple_time_step_s: float | None = None, self_filter: bool = True) -> None:
        """`crumple_time_step_s`: the physics step fresh cloths are crumpled with, in this world before the arm
        is added (default: `sim`'s own). With the fast gripper's step an arm-mode world starts from the same
        cloth as the fast evaluation, and the cloth keeps its flat rest shape (a crumpled state laid in from
        another world would not: ClothWorld.set_vertices). `self_filter` (arm mode): show the arm's pixels as
        bare table in the observations (RobotSelfFilter at the arm's joint positions), as the policy saw the
        fast gripper's world in training; False keeps the arm in view."""
        self.sim, self.primitives, self.side_px, self.episode_steps = sim, primitives, side_px, episode_steps
        self.crumple_time_step_s = crumple_time_step_s
        self.world = ClothWorld(sim)
        self.camera = sim.camera.policy_camera()
        self.self_filter = RobotSelfFilter() if sim.with_arm and self_filter else None
        self.executor: FastExecutor | ArmExecutor | None = None
        self.steps = 0
        self.start_coverage = 0.0

    def close(self) -> None:
        self.world.close()
        if self.self_filter is not None:
            self.self_filter.close()

    def __enter__(self) -> ClothEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _make_executor(self) -> None:
        cls = ArmExecutor if self.sim.with_arm else FastExecutor
        self.executor = cls(self.world, self.primitives, self.sim.workspace)

    def reset(self, rng: np.random.Generator, task: Task | None = None, start: Start | None = None) -> Observation:
        """A new episode: the task's state, or a fresh cloth (domain-randomised) drawn and shaped with `rng` as
        `start` says (None: crumpled, of the sim's size preset)."""
        start = start if start is not None else Start()
        if task is not None:
            restore(self.world, task)
        else:
            ranges = self.sim.cloth if start.preset is None else dataclasses.replace(
                self.sim.cloth, size_preset=start.preset, width_m=None, length_m=None)
            try:
                if start.fold is None:
                    crumple_fresh(self.world, rng, ranges, max_redraws=MAX_CRUMPLE_REDRAWS - 1,
                                  time_step_s=self.crumple_time_step_s)
                else:
                    fold_fresh(self.world, rng, ranges, start.fold, max_redraws=MAX_CRUMPLE_REDRAWS - 1,
                               time_step_s=self.crumple_time_step_s)
            except CrumpleFailed as exc:
                raise EpisodeFailed(str(exc)) from exc
        if self.world.panda is not None:
            self.world.panda.brake()  # as sim_node starts an episode; the first torque command releases it
        self._make_executor()
        self.steps = 0
        self.start_coverage = self.world.coverage()
        return self.observe()

    def observe(self) -> Observation:
        view = self.world.render(self.camera)
        obs = policy_view(view.rgb, view.depth_m, self.camera, self.side_px, self.sim.workspace)
        if self.self_filter is not None and self.world.panda is not None:
            obs = mask_robot(obs, self.self_filter.mask(self.world.panda.joint_state().q_rad, obs.camera))
        return obs

    def coverage(self) -> float:
        return self.world.coverage()

    def goal_problem(self, goal: PrimitiveGoal) -> str | None:
        """Why `step(goal)` would reject the goal from the arm's current position, or None."""
        assert self.executor is not None, "call reset() first"
        return goal_problem(goal, self.primitives, self.sim.workspace, self.executor.tcp_position())

    @property
    def done(self) -> bool:
        return self.steps >= self.episode_steps

    def step(self, goal: PrimitiveGoal) -> tuple[Observation, float, StepInfo]:
        """Execute `goal`; returns (next observation, reward C(s')/C_max, info). EpisodeFailed if the cloth
        exploded; a goal the validator rejects moves nothing and returns the unchanged coverage."""
        assert self.executor is not None, "call reset() first"
        self.steps += 1
        t0 = time.perf_counter()
        try:
            result: ExecutionResult = self.executor.run(goal)
        except GoalError as exc:
            cov = self.world.coverage()
            return self.observe(), cov, StepInfo(cov, cov, False, rejected=str(exc))
        except ClothExplodedError as exc:
            raise EpisodeFailed(str(exc)) from exc
        # arm mode: s' is the state after the move home that ends every goal, as on primitives_node (the arm's
        # links may touch the cloth on the way)
        coverage_after = result.coverage_after
        t1 = time.perf_counter()
        obs = self.observe()
        phases = {**result.phase_wall_s, "render": time.perf_counter() - t1}
        return obs, coverage_after, StepInfo(
            result.coverage_before, coverage_after, result.grasp_success, sim_s=result.sim_duration_s,
            wall_s=time.perf_counter() - t0, phase_wall_s=phases, grasp_distance_m=result.grasp_distance_m,
            grasp_tcp_error_m=result.grasp_tcp_error_m, release_error_m=result.release_error_m,
            tracking_rms_m=result.tracking_rms_m, tracking_max_m=result.tracking_max_m, failure=result.failure,
            home_failure=result.home_failure)
