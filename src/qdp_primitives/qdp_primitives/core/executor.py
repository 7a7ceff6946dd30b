"""Run a planned primitive in the simulator, with the fast gripper or with the Panda under impedance control.

Both modes play the same `CartesianTrajectory` at the physics rate and give the cloth the same time after
the release, so their outcomes can be compared (bench/mode_gap.py):
- fast mode: the kinematic gripper follows the trajectory's position and velocity exactly; the approach
  and descent (which do not touch the cloth: the fast gripper has no collision shape) are skipped and
  the retreat is replaced by the same time of settling;
- arm mode: `CartesianImpedanceController` turns the trajectory into joint torques at 1 kHz; a tracking
  error above the limit or a joint leaving its range aborts the primitive, and the arm holds still. A
  primitive that would start with a joint in a limit's zone (`joint_limit_zone_rad`, e.g. after such an
  abort) first moves the arm to the ready posture in joint space (`JointMove`, `joint_move_home`) and is
  planned from there: from a stretched arm no straight TCP line may be feasible within the joint limits.
A missed grasp skips the segments that would carry the cloth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from qdp_common.workspace import Workspace
from qdp_franka_sim.core.gripper import ArmGripper, FastGripper, Gripper
from qdp_franka_sim.core.panda import HOME_Q
from qdp_franka_sim.core.world import ClothWorld
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal, plan, retreat_after_miss
from qdp_primitives.core.trajectory import CartesianTrajectory, Event, RestToRestProfile, Segment

HOME_TCP_M = (0.3069, 0.0, 0.4869)
"""TCP position of the Panda's ready posture (panda.HOME_Q) [m]; where the fast gripper waits."""
R_TCP_DOWN = np.diag([1.0, -1.0, -1.0])
"""TCP orientation at the ready posture: pointing down (world z = -tcp z)."""
ARM_TIME_STEP_S = 0.001
JOINT_MOVE_SPEED_RAD_S = 1.0
"""Largest joint speed of a joint-space move to the ready posture [rad/s] (the Panda's limit: 2.175 rad/s);
from the workspace's far corners the TCP then moves no faster than on the Cartesian moves (0.4 m/s peak)."""
JOINT_MOVE_ACCELERATION_RAD_S2 = 1.0
"""Largest joint acceleration of such a move [rad/s^2]."""
JOINT_MOVE_JERK_RAD_S3 = 10.0
"""Largest joint jerk of such a move [rad/s^3]."""
JOINT_MOVE_MIN_S = 1.0
"""Shortest joint-space move [s], as for the Cartesian moves around a primitive."""


@dataclass(frozen=True)
class JointMove:
    """Rest to rest along the straight joint-space line from `q_start_rad` to `q_end_rad` (7,) [rad],
    jerk-limited (ruckig) in the joint that moves farthest."""

    name: str
    q_start_rad: np.ndarray
    q_end_rad: np.ndarray
    profile: RestToRestProfile = field(repr=False)

    @property
    def duration_s(self) -> float:
        """Duration of the move [s]."""
        return self.profile.duration_s

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(7,) q [rad], dq [rad/s], ddq [rad/s^2] at time `t_s` (clamped to [0, duration_s])."""
        s, ds, dds = self.profile.at(t_s)
        unit = (self.q_end_rad - self.q_start_rad) / self.profile.length
        return self.q_start_rad + s * unit, ds * unit, dds * unit


def joint_move_home(name: str, q_rad: np.ndarray) -> JointMove:
    """The joint-space move from `q_rad` (7,) [rad] to the ready posture panda.HOME_Q."""
    start, home = np.asarray(q_rad, dtype=float).copy(), np.array(HOME_Q)
    length = max(float(np.abs(home - start).max()), 1e-6)  # already there: a still move of JOINT_MOVE_MIN_S
    limits = (JOINT_MOVE_SPEED_RAD_S, JOINT_MOVE_ACCELERATION_RAD_S2, JOINT_MOVE_JERK_RAD_S3)
    duration = max(JOINT_MOVE_MIN_S, RestToRestProfile.min_duration(length, *limits))
    return JointMove(name, start, home, RestToRestProfile.plan(length, duration, *limits))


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


class PrimitiveExecutor:
    """Common loop: play segments, fire grasp/release events, measure coverage."""

    def __init__(self, world: ClothWorld, config: PrimitiveConfig, workspace: Workspace) -> None:
        self.world = world
        self.config = config
        self.workspace = workspace
        self.gripper: Gripper = self._make_gripper()

    def _make_gripper(self) -> Gripper:
        raise NotImplementedError

    def tcp_position(self) -> np.ndarray:
        """(3,) current TCP position [m]."""
        return self.gripper.tcp_position()

    def run(self, goal: PrimitiveGoal) -> ExecutionResult:
        """Validate, plan and execute `goal`; GoalError (nothing executed) for a bad goal."""
        recovery = self._recovery_move()
        start = self.tcp_position() if recovery is None else self._tcp_at(recovery.q_end_rad)
        trajectory = plan(goal, self.config, self.workspace, start, R_TCP_DOWN)
        start_wall, start_sim = time.perf_counter(), self.world.time_s
        before = self.world.coverage()
        grasp = None
        failure = None
        released_at = None
        grasp_tcp_error = release_error = float("nan")
        played: list[Segment] = []
        phases: dict[str, float] = {}
        if recovery is not None:
            t0 = time.perf_counter()
            failure = self._play_joint(recovery)
            phases[recovery.name] = time.perf_counter() - t0
        segments = list(trajectory.segments) if failure is None else []
        while segments:
            segment = segments.pop(0)
            if segment.holds_cloth and (grasp is None or not grasp.success):
                # A missed grasp: nothing to carry. Straight up from where the TCP is (the planned retreat
                # starts at the place, which the arm never reached), and that is all.
                last = played[-1] if played else segment
                segment, segments = retreat_after_miss(last.sample(last.duration_s)[0], self.config), []
            played.append(segment)
            t0 = time.perf_counter()
            failure = self._play(segment, trajectory)
            phases[segment.name] = time.perf_counter() - t0
            if failure is not None:
                break
            if segment.event_at_end is Event.GRASP:
                planned = segment.sample(segment.duration_s)[0]
                grasp_tcp_error = float(np.linalg.norm(self.tcp_position() - planned))
                grasp = self.gripper.grasp()
            elif segment.event_at_end is Event.RELEASE:
                released_at = self._held_vertex_position()
                if released_at is not None:
                    planned = segment.sample(segment.duration_s)[0]
                    release_error = float(np.linalg.norm(np.asarray(released_at[:2]) - planned[:2]))
                self.gripper.release()
        self.gripper.release()
        t0 = time.perf_counter()
        self._settle(self.config.settle_s)
        phases["settle"] = time.perf_counter() - t0
        errors = self._tracking_errors()
        return ExecutionResult(
            primitive=goal.primitive, coverage_before=before, coverage_after=self.world.coverage(),
            grasp_success=bool(grasp and grasp.success), grasped_vertex=grasp.vertex_id if grasp and grasp.success else None,
            sim_duration_s=self.world.time_s - start_sim, wall_s=time.perf_counter() - start_wall,
            tracking_rms_m=float(np.sqrt(np.mean(errors**2))) if errors.size else 0.0,
            tracking_max_m=float(errors.max()) if errors.size else 0.0, failure=failure, phase_wall_s=phases,
            released_at_m=released_at, grasp_distance_m=grasp.distance_m if grasp else float("nan"),
            grasp_tcp_error_m=grasp_tcp_error, release_error_m=release_error,
        )

    def _held_vertex_position(self) -> tuple[float, float, float] | None:
        vid = self.gripper.held_vertex
        return None if vid is None else tuple(float(c) for c in self.world.vertices()[vid])

    def _recovery_move(self) -> JointMove | None:
        """The joint-space move to run before the primitive (None: plan from where the TCP is)."""
        return None

    def _tcp_at(self, q_rad: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _play_joint(self, move: JointMove) -> str | None:
        raise NotImplementedError

    def _play(self, segment: Segment, trajectory: CartesianTrajectory) -> str | None:
        raise NotImplementedError

    def _settle(self, duration_s: float) -> None:
        raise NotImplementedError

    def _tracking_errors(self) -> np.ndarray:
        return np.zeros(0)


class FastExecutor(PrimitiveExecutor):
    """The fast gripper follows the trajectory exactly (training)."""

    def __init__(self, world: ClothWorld, config: PrimitiveConfig, workspace: Workspace) -> None:
        if world.panda is not None:
            raise ValueError("the fast executor needs a world without the arm (SimConfig.with_arm = false)")
        super().__init__(world, config, workspace)

    def _make_gripper(self) -> Gripper:
        return FastGripper(self.world, np.array(HOME_TCP_M))

    def _play(self, segment: Segment, trajectory: CartesianTrajectory) -> str | None:
        gripper = self.gripper
        assert isinstance(gripper, FastGripper)
        if segment.name in ("approach", "descend"):
            gripper.move(segment.sample(segment.duration_s)[0])  # collision-free: nothing to simulate
            return None
        if segment.name == "retreat":
            self._settle(segment.duration_s)
            gripper.move(segment.sample(segment.duration_s)[0])
            return None
        dt = self.world.config.physics.time_step_s
        steps = max(1, int(np.ceil(segment.duration_s / dt)))

        def command(i: int) -> None:
            pos, vel, _ = segment.sample(min((i + 1) * dt, segment.duration_s))
            gripper.move(pos, vel)

        self.world.step(steps, command)
        return None

    def _settle(self, duration_s: float) -> None:
        if duration_s > 0:
            self.world.run_for(duration_s)


class ArmExecutor(PrimitiveExecutor):
    """The Panda tracks the trajectory under Cartesian impedance control at 1 kHz (full system)."""

    def __init__(self, world: ClothWorld, config: PrimitiveConfig, workspace: Workspace,
                 impedance: object | None = None) -> None:
        from qdp_primitives.core.impedance import CartesianImpedanceController, ImpedanceConfig

        if world.panda is None:
            raise ValueError("the arm executor needs a world with the arm (SimConfig.with_arm = true)")
        if abs(world.config.physics.time_step_s - ARM_TIME_STEP_S) > 1e-12:
            raise ValueError(f"arm mode runs the controller at 1 kHz: set physics.time_step_s = {ARM_TIME_STEP_S} "
                             f"(got {world.config.physics.time_step_s})")
        super().__init__(world, config, workspace)
        self.controller = CartesianImpedanceController(impedance or ImpedanceConfig(), ARM_TIME_STEP_S)
        self.controller.reset(world.panda.joint_state().q_rad)
        self._errors: list[float] = []

    def _make_gripper(self) -> Gripper:
        return ArmGripper(self.world)

    def go_home(self) -> str | None:
        """Move the arm to the ready posture in joint space (as primitives_node ends every goal), out of the
        camera's way over the cloth; None, or why the move stopped (the arm then holds still)."""
        panda = self.world.panda
        assert panda is not None
        return self._play_joint(joint_move_home("home", panda.joint_state().q_rad))

    def _recovery_move(self) -> JointMove | None:
        panda = self.world.panda
        assert panda is not None
        q = panda.joint_state().q_rad
        return joint_move_home("recover", q) if self.controller.joints_in_limit_zone(q) else None

    def _tcp_at(self, q_rad: np.ndarray) -> np.ndarray:
        return self.controller.tcp_pose(q_rad)[0]

    def _play_joint(self, move: JointMove) -> str | None:
        from qdp_primitives.core.impedance import JointLimitError

        panda = self.world.panda
        assert panda is not None

        def step(i: int) -> None:
            js = panda.joint_state()
            reference = move.sample(min((i + 1) * ARM_TIME_STEP_S, move.duration_s))
            panda.apply_torques(self.controller.joint_torque(js.q_rad, js.dq_rad_s, *reference))

        try:
            self.world.step(max(1, int(np.ceil(move.duration_s / ARM_TIME_STEP_S))), step)
            self.controller.check_clear_of_margin(panda.joint_state().q_rad)
        except JointLimitError as exc:
            self.controller.start_hold()
            self._settle(1.0)
            return f"{move.name}: {exc}"
        self.controller.set_posture(move.q_end_rad)
        return None

    def _step_controller(self, target: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        panda = self.world.panda
        assert panda is not None
        js = panda.joint_state()
        if target is None:
            tau = self.controller.hold_torque(js.q_rad, js.dq_rad_s)
        else:
            tau = self.controller.compute(js.q_rad, js.dq_rad_s, target[0], target[1], target[2], R_TCP_DOWN)
            self._errors.append(self.controller.last_position_error_m)
        panda.apply_torques(tau)

    def _play(self, segment: Segment, trajectory: CartesianTrajectory) -> str | None:
        from qdp_primitives.core.impedance import JointLimitError, TrackingError

        steps = max(1, int(np.ceil(segment.duration_s / ARM_TIME_STEP_S)))
        try:
            self.world.step(steps, lambda i: self._step_controller(
                segment.sample(min((i + 1) * ARM_TIME_STEP_S, segment.duration_s))))
        except (TrackingError, JointLimitError) as exc:
            self.controller.start_hold()
            self.gripper.release()
            self._settle(1.0)
            return f"{segment.name}: {exc}"
        return None

    def _settle(self, duration_s: float) -> None:
        if duration_s <= 0:
            return
        self.controller.start_hold()
        self.world.run_for(duration_s, lambda _i: self._step_controller(None))

    def _tracking_errors(self) -> np.ndarray:
        errors = np.array(self._errors)
        self._errors = []
        return errors
