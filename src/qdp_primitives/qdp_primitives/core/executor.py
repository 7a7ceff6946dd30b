"""Run a planned primitive in the simulator, with the fast gripper or with the Panda under impedance control.

Both executors take a `PrimitiveGoal` and return an `ExecutionResult` (`run`), play the same
`CartesianTrajectory` at the physics rate and give the cloth the same time after the release, so their
outcomes can be compared (bench/mode_gap.py):
- `FastExecutor` (training): the kinematic gripper follows the trajectory's position and velocity exactly; the
  approach and descent (which do not touch the cloth: the fast gripper has no collision shape) are skipped
  and the retreat is replaced by the same time of settling. A missed grasp skips the segments that would
  carry the cloth.
- `ArmExecutor` (the full system): drives `stepper.PrimitiveRun`, the step-by-step run that primitives_node
  executes over the lockstep, in this process (`in_process.run_in_world`): the same impedance law at 1 kHz,
  the same handling of a missed grasp, of an abort (tracking error, joint limit), of a start with a joint in
  a limit's zone ("recover"), the same move home in joint space after the retreat and the same settling.
  An arm result is a result of the deployed code; this module only measures it. With `controller="external"`
  the run streams pose targets (qdp_primitives.core.reference) to the robot's controller, played by
  `HeldTargetController`, as primitives_node does in external mode.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from qdp_common.core.robot import GraspResult
from qdp_common.workspace import Workspace
from qdp_franka_sim.core.gripper import ArmGripper, FastGripper
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.impedance import CartesianImpedanceController, ImpedanceConfig
from qdp_primitives.core.in_process import RunListener, run_in_world
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal, plan, retreat_after_miss
from qdp_primitives.core.reference import Controller, HeldTargetController, ReferenceConfig, ReferenceLaw
from qdp_primitives.core.stepper import HOME_TCP_M, R_TCP_DOWN, PrimitiveRun
from qdp_primitives.core.trajectory import CartesianTrajectory, Event, Segment

ARM_TIME_STEP_S = 0.001
"""Physics step of an arm world [s]: the impedance controller's period, one torque per step."""

__all__ = ["ARM_TIME_STEP_S", "HOME_TCP_M", "R_TCP_DOWN", "ArmExecutor", "ExecutionResult", "Executor",
           "FastExecutor"]


@dataclass(frozen=True)
class ExecutionResult:
    """What happened when a primitive ran."""

    primitive: str
    coverage_before: float
    coverage_after: float
    grasp_success: bool
    grasped_vertex: int | None
    sim_duration_s: float
    wall_s: float
    tracking_rms_m: float = 0.0
    """RMS TCP position error over the whole motion (arm mode; 0 in fast mode) [m]."""
    tracking_max_m: float = 0.0
    failure: str | None = None
    """None on success, else why the primitive was aborted (the arm then held still)."""
    home_failure: str | None = None
    """Why the arm's move home after the primitive stopped (arm mode), None if it got there (or had none)."""
    released_at_m: tuple[float, float, float] | None = None
    """Where the held vertex was when it was let go [m] (None if nothing was held)."""
    phase_wall_s: dict[str, float] = field(default_factory=dict)
    grasp_distance_m: float = float("nan")
    """Distance from the TCP to the nearest cloth vertex when the gripper closed [m] (NaN: it never closed)."""
    grasp_tcp_error_m: float = float("nan")
    """Distance from the TCP to the planned grasp point when the gripper closed [m] (NaN: it never closed)."""
    release_error_m: float = float("nan")
    """Distance in the table plane from the held vertex to the planned release point when it was let go [m]
    (NaN: nothing was held)."""


class Executor(Protocol):
    """What training and evaluation need of an executor (FastExecutor, ArmExecutor)."""

    def tcp_position(self) -> np.ndarray:
        """(3,) current TCP position [m]."""

    def run(self, goal: PrimitiveGoal) -> ExecutionResult:
        """Validate, plan and execute `goal`; GoalError (nothing executed) for a bad goal."""


class FastExecutor:
    """The fast gripper follows the trajectory exactly (training)."""

    def __init__(self, world: ClothWorld, config: PrimitiveConfig, workspace: Workspace) -> None:
        if world.panda is not None:
            raise ValueError("the fast executor needs a world without the arm (SimConfig.with_arm = false)")
        self.world = world
        self.config = config
        self.workspace = workspace
        self.gripper = FastGripper(world, np.array(HOME_TCP_M))

    def tcp_position(self) -> np.ndarray:
        """(3,) current TCP position [m]."""
        return self.gripper.tcp_position()

    def run(self, goal: PrimitiveGoal) -> ExecutionResult:
        """Validate, plan and execute `goal`; GoalError (nothing executed) for a bad goal."""
        trajectory = plan(goal, self.config, self.workspace, self.tcp_position(), R_TCP_DOWN)
        start_wall, start_sim = time.perf_counter(), self.world.time_s
        before = self.world.coverage()
        grasp = None
        released_at = None
        grasp_tcp_error = release_error = float("nan")
        played: list[Segment] = []
        phases: dict[str, float] = {}
        segments = list(trajectory.segments)
        while segments:
            segment = segments.pop(0)
            if segment.holds_cloth and (grasp is None or not grasp.success):
                # A missed grasp: nothing to carry. Straight up from where the TCP is (the planned retreat
                # starts at the place, which the gripper never reached), and that is all.
                last = played[-1] if played else segment
                segment, segments = retreat_after_miss(last.sample(last.duration_s)[0], self.config), []
            played.append(segment)
            t0 = time.perf_counter()
            self._play(segment)
            phases[segment.name] = time.perf_counter() - t0
            if segment.event_at_end is Event.GRASP:
                planned = segment.sample(segment.duration_s)[0]
                grasp_tcp_error = float(np.linalg.norm(self.tcp_position() - planned))
                grasp = self.gripper.grasp()
            elif segment.event_at_end is Event.RELEASE:
                released_at = _held_vertex_position(self.world, self.gripper.held_vertex)
                if released_at is not None:
                    planned = segment.sample(segment.duration_s)[0]
                    release_error = float(np.linalg.norm(np.asarray(released_at[:2]) - planned[:2]))
                self.gripper.release()
        self.gripper.release()
        t0 = time.perf_counter()
        self._settle(self.config.settle_s)
        phases["settle"] = time.perf_counter() - t0
        return ExecutionResult(
            primitive=goal.primitive, coverage_before=before, coverage_after=self.world.coverage(),
            grasp_success=bool(grasp and grasp.success),
            grasped_vertex=grasp.vertex_id if grasp and grasp.success else None,
            sim_duration_s=self.world.time_s - start_sim, wall_s=time.perf_counter() - start_wall,
            phase_wall_s=phases, released_at_m=released_at,
            grasp_distance_m=grasp.distance_m if grasp else float("nan"),
            grasp_tcp_error_m=grasp_tcp_error, release_error_m=release_error,
        )

    def _play(self, segment: Segment) -> None:
        gripper = self.gripper
        if segment.name in ("approach", "descend"):
            gripper.move(segment.sample(segment.duration_s)[0])  # collision-free: nothing to simulate
            return
        if segment.name == "retreat":
            self._settle(segment.duration_s)
            gripper.move(segment.sample(segment.duration_s)[0])
            return
        dt = self.world.config.physics.time_step_s
        steps = max(1, int(np.ceil(segment.duration_s / dt)))

        def command(i: int) -> None:
            pos, vel, _ = segment.sample(min((i + 1) * dt, segment.duration_s))
            gripper.move(pos, vel)

        self.world.step(steps, command)

    def _settle(self, duration_s: float) -> None:
        if duration_s > 0:
            self.world.run_for(duration_s)


class ArmExecutor:
    """The Panda runs the goal as primitives_node runs it: `PrimitiveRun` under Cartesian impedance control at
    1 kHz, here driven in-process (`run_in_world`)."""

    def __init__(self, world: ClothWorld, config: PrimitiveConfig, workspace: Workspace,
                 impedance: ImpedanceConfig | None = None, controller: Controller = "internal",
                 reference: ReferenceConfig | None = None) -> None:
        """`controller`: "internal" (this law's torques at 1 kHz) or "external" (pose targets streamed as
        `reference` says to the robot's controller, whose gains are `impedance`'s)."""
        if controller not in ("internal", "external"):
            raise ValueError(f"controller = {controller!r} must be 'internal' or 'external'")
        if world.panda is None:
            raise ValueError("the arm executor needs a world with the arm (SimConfig.with_arm = true)")
        if abs(world.config.physics.time_step_s - ARM_TIME_STEP_S) > 1e-12:
            raise ValueError(f"arm mode runs the controller at 1 kHz: set physics.time_step_s = {ARM_TIME_STEP_S} "
                             f"(got {world.config.physics.time_step_s})")
        self.world = world
        self.config = config
        self.workspace = workspace
        self.gripper = ArmGripper(world)
        self.robot: HeldTargetController | None = None
        if controller == "internal":
            self.controller = CartesianImpedanceController(impedance or ImpedanceConfig(), ARM_TIME_STEP_S)
        else:
            self.controller = ReferenceLaw(reference or ReferenceConfig(), impedance)
            self.robot = HeldTargetController(impedance, ARM_TIME_STEP_S)
        self.controller.reset(world.panda.joint_state().q_rad)

    def tcp_position(self) -> np.ndarray:
        """(3,) current TCP position [m]."""
        return self.gripper.tcp_position()

    def run(self, goal: PrimitiveGoal,
            on_state: Callable[[np.ndarray, np.ndarray], None] | None = None) -> ExecutionResult:
        """Validate, plan and execute `goal`, ending at the ready posture; GoalError (nothing executed) for a
        bad goal. `on_state(q_rad, dq_rad_s)`, if given, sees every joint state the run is given."""
        panda = self.world.panda
        assert panda is not None
        run = PrimitiveRun(goal, self.config, self.workspace, self.controller, panda.joint_state().q_rad)
        start_wall, start_sim = time.perf_counter(), self.world.time_s
        before = self.world.coverage()
        measure = _Measurement(run, self, on_state)
        stats = run_in_world(run, self.world, self.gripper, measure, self.robot)
        measure.finish()
        grasp = measure.grasp
        at_home = stats.failed_phase == "home"
        return ExecutionResult(
            primitive=goal.primitive, coverage_before=before, coverage_after=self.world.coverage(),
            grasp_success=stats.grasp_success, grasped_vertex=grasp.vertex_id if grasp and grasp.success else None,
            sim_duration_s=self.world.time_s - start_sim, wall_s=time.perf_counter() - start_wall,
            tracking_rms_m=stats.tracking_rms_m, tracking_max_m=stats.tracking_max_m,
            failure=None if at_home else stats.failure, home_failure=stats.failure if at_home else None,
            released_at_m=measure.released_at, phase_wall_s=measure.phases,
            grasp_distance_m=grasp.distance_m if grasp else float("nan"),
            grasp_tcp_error_m=measure.grasp_tcp_error_m, release_error_m=measure.release_error_m,
        )


class _Measurement(RunListener):
    """What ArmExecutor reports beyond RunStats: wall time per phase, the grasp and the release errors."""

    def __init__(self, run: PrimitiveRun, executor: ArmExecutor,
                 on_state: Callable[[np.ndarray, np.ndarray], None] | None) -> None:
        self.run, self.executor, self.user_on_state = run, executor, on_state
        self.phases: dict[str, float] = {}
        self._phase, self._since = run.stats.phase, time.perf_counter()
        self.grasp: GraspResult | None = None
        self.grasp_tcp_error_m = float("nan")
        self.released_at: tuple[float, float, float] | None = None
        self.release_error_m = float("nan")

    def on_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> None:
        self.finish()
        if self.user_on_state is not None:
            self.user_on_state(q_rad, dq_rad_s)

    def finish(self) -> None:
        """Add the wall time since the last joint state to the phase the run was in."""
        now = time.perf_counter()
        self.phases[self._phase] = self.phases.get(self._phase, 0.0) + now - self._since
        self._phase, self._since = self.run.stats.phase, now

    def on_grasp(self, result: GraspResult) -> None:
        self.grasp = result
        planned = _event_point(self.run.trajectory, Event.GRASP)
        self.grasp_tcp_error_m = float(np.linalg.norm(self.executor.tcp_position() - planned))

    def on_release(self) -> None:
        if self.run.stats.failure is not None:
            return  # opened after an abort: not a release
        self.released_at = _held_vertex_position(self.executor.world, self.executor.gripper.held_vertex)
        if self.released_at is not None:
            planned = _event_point(self.run.trajectory, Event.RELEASE)
            self.release_error_m = float(np.linalg.norm(np.asarray(self.released_at[:2]) - planned[:2]))


def _event_point(trajectory: CartesianTrajectory, event: Event) -> np.ndarray:
    """(3,) planned TCP position at the end of the segment that fires `event` [m]."""
    segment = next(s for s in trajectory.segments if s.event_at_end is event)
    return segment.sample(segment.duration_s)[0]


def _held_vertex_position(world: ClothWorld, vertex_id: int | None) -> tuple[float, float, float] | None:
    return None if vertex_id is None else tuple(float(c) for c in world.vertices()[vertex_id])
