"""One primitive on the arm, one control period at a time: joint states in, torques and gripper commands out.

`PrimitiveRun` is what primitives_node executes over DDS and what benchmarks and tests run in-process
(qdp_primitives.core.in_process.run_in_world): the same planned segments, the same impedance law, the same handling
of a missed grasp (the carrying segments are skipped), of an abort (tracking error, joint limit, a cancel: the
gripper opens and the arm holds for `abort_hold_s`) and of the settling time at the end (the arm holds). After the
primitive's own retreat the arm returns to the ready posture (robot.HOME_Q), out of the camera's view of the cloth,
in joint space: a straight TCP line home can need a joint beyond its limit when the arm is stretched (a place at the
workspace's far corner pulls the elbow through its singularity; README). A goal that would start with a joint in a
limit's zone (after such an abort) first moves there in joint space too ("recover") and is planned from the ready
pose.

Driving protocol: `req = run.start(q, dq)`; then while `req` is not None: a `Torque` is applied for one control
period (a `PoseTarget`, with a ReferenceLaw as the controller: streamed to the robot's controller for one
period) and the next joint state goes back with `run.send_state(q, dq)`; a `Gripper` command is executed (nothing
moves meanwhile) and its outcome goes back with `run.send_gripper(success)`. Nothing here knows what drives it: no
simulator is imported (primitives_node runs it on a real cell's joint states).
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass, field

import numpy as np

from qdp_common.core.robot import HOME_Q
from qdp_common.fields import bounded, check_bounds, ruled
from qdp_common.workspace import Workspace
from qdp_primitives.core.impedance import CartesianImpedanceController, JointLimitError, TrackingError
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal, _move_time, plan, retreat_after_miss
from qdp_primitives.core.reference import PoseTarget, ReferenceLaw
from qdp_primitives.core.trajectory import Event, RestToRestProfile, Segment

ABORT_HOLD_S = 1.0
"""Sim time the arm holds still after an aborted primitive before the run ends [s]."""
HOME_TCP_M = (0.3069, 0.0, 0.4869)
"""TCP position of the Panda's ready posture (robot.HOME_Q) [m]; where the fast gripper waits."""
R_TCP_DOWN = np.diag([1.0, -1.0, -1.0])
"""TCP orientation at the ready posture: pointing down (world z = -tcp z)."""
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
    """The joint-space move from `q_rad` (7,) [rad] to the ready posture robot.HOME_Q."""
    start, home = np.asarray(q_rad, dtype=float).copy(), np.array(HOME_Q)
    length = max(float(np.abs(home - start).max()), 1e-6)  # already there: a still move of JOINT_MOVE_MIN_S
    limits = (JOINT_MOVE_SPEED_RAD_S, JOINT_MOVE_ACCELERATION_RAD_S2, JOINT_MOVE_JERK_RAD_S3)
    duration = max(JOINT_MOVE_MIN_S, RestToRestProfile.min_duration(length, *limits))
    return JointMove(name, start, home, RestToRestProfile.plan(length, duration, *limits))


@dataclass(frozen=True)
class ExecutionConfig:
    """How primitives_node runs goals on the robot (its `node.*` parameters)."""

    control_period_s: float = bounded(0.001, 0.0001, 0.01)
    """Period of the impedance controller [s]; the robot's joint states must come this often in sim time."""
    state_timeout_s: float = bounded(2.0, 0.05, 60.0)
    """Wall time without a joint state during a primitive after which the goal fails (robot or sim gone) [s]."""
    gripper_timeout_s: float = bounded(2.0, 0.05, 60.0)
    """Wall time to wait for the gripper's result (franka_gripper's grasp or move) before the goal fails [s]."""
    coverage_wait_s: float = bounded(5.0, 0.0, 30.0)
    """Wall time to wait, after a primitive, for a coverage measured after it ended [s] (the sim measures it every
    `episode_period_s` of sim time, 0.5 s by default: 1.7 s of wall time at a real-time factor of 0.3)."""
    status_period_s: float = bounded(0.5, 0.01, 10.0)
    """Sim time between RUNNING statuses (and action feedback) during a primitive [s]."""
    coverage_topic: str = ruled("", "empty, or a topic name without spaces")
    """Where the statuses' coverage before and after comes from: "" = the sim's ground truth (`episode`,
    EpisodeState.coverage); a topic of qdp_interfaces/ClothCoverage = the camera's (coverage_node's
    `perception/coverage`), as on a real cell, which has no ground truth."""

    def __post_init__(self) -> None:
        check_bounds(self, "node.")
        if any(c.isspace() for c in self.coverage_topic):
            raise ValueError(f"node.coverage_topic = {self.coverage_topic!r}: a topic name has no spaces (\"\" = the "
                             "sim's episode)")


@dataclass(frozen=True)
class Torque:
    """Apply these (7,) joint torques [N m] for one control period."""

    torque_nm: np.ndarray


@dataclass(frozen=True)
class Gripper:
    """Close (grasp the cloth) or open the gripper, then report whether it holds the cloth: primitives_node sends
    it as franka_gripper's grasp or move goal (GripperConfig) and answers with the result's `success`."""

    close: bool


@dataclass(frozen=True)
class GripperConfig:
    """The franka_gripper goals primitives_node sends (its `gripper.*` parameters): a grasp closes on the cloth, a
    move opens the hand. Limits are the Franka Hand's."""

    grasp_width_m: float = bounded(0.0, 0.0, 0.08)
    """Width the grasp closes to [m] (cloth is thin: the fingers close on it)."""
    grasp_epsilon_inner_m: float = bounded(0.005, 0.0, 0.08)
    """A grasp succeeds if the fingers stop no more than this narrower than `grasp_width_m` [m]
    (franka_msgs/GraspEpsilon's default)."""
    grasp_epsilon_outer_m: float = bounded(0.005, 0.0, 0.08)
    """... and no more than this wider [m]; on a real hand a few layers of cloth stop the fingers within it, so a
    thin cloth's grasp and a miss can read alike (the sim decides by its anchor)."""
    grasp_speed_mps: float = bounded(0.1, 0.001, 0.1)
    """Closing speed [m/s]."""
    grasp_force_n: float = bounded(20.0, 0.0, 70.0)
    """Grasp force [N]."""
    open_width_m: float = bounded(0.08, 0.0, 0.08)
    """Width a move opens the hand to [m] (the sim releases the cloth at its pinch width, 0.02 m, or wider)."""
    open_speed_mps: float = bounded(0.1, 0.001, 0.1)
    """Opening speed [m/s]."""

    def __post_init__(self) -> None:
        check_bounds(self, "gripper.")


Request = Torque | PoseTarget | Gripper
"""A PoseTarget comes instead of a Torque in external mode (the run's controller a ReferenceLaw): stream it to the
robot's Cartesian controller and send back the joint state one period later."""


@dataclass
class RunStats:
    """What the run did so far (final once the run has ended)."""

    phase: str = "start"
    steps_done: int = 0
    steps_planned: int = 0
    grasp_success: bool = False
    failure: str | None = None
    failed_phase: str | None = None
    """The phase `failure` happened in (a segment's name, "recover" or "home"), None without a failure."""
    errors_m: list[float] = field(default_factory=list)
    steps_per_phase: dict[str, int] = field(default_factory=dict)

    @property
    def progress(self) -> float:
        """Fraction of the planned control periods done (0..1)."""
        return min(1.0, self.steps_done / self.steps_planned) if self.steps_planned else 0.0

    @property
    def tracking_rms_m(self) -> float:
        """RMS TCP position error over the tracked motion [m]."""
        return float(np.sqrt(np.mean(np.square(self.errors_m)))) if self.errors_m else 0.0

    @property
    def tracking_max_m(self) -> float:
        """Largest TCP position error over the tracked motion [m]."""
        return float(max(self.errors_m)) if self.errors_m else 0.0


class PrimitiveRun:
    """A validated, planned primitive executed by feeding it the arm's joint states every `dt_s`."""

    def __init__(self, goal: PrimitiveGoal, config: PrimitiveConfig, workspace: Workspace,
                 controller: CartesianImpedanceController | ReferenceLaw, q_rad: np.ndarray) -> None:
        """Plan `goal` from the TCP pose at joint posture `q_rad` (7,), or from the ready pose if a joint is
        in a limit's zone there (the run then starts with the move home); GoalError if it must not run."""
        self.controller = controller
        self.config = config
        self.dt_s = controller.dt_s
        self.recovery = joint_move_home("recover", q_rad) if controller.joints_in_limit_zone(q_rad) else None
        start_tcp, _ = controller.tcp_pose(q_rad if self.recovery is None else self.recovery.q_end_rad)
        self.trajectory = plan(goal, config, workspace, start_tcp, R_TCP_DOWN)
        last = self.trajectory.segments[-1].sample(self.trajectory.segments[-1].duration_s)[0]
        # The move home is planned when the retreat has ended; until then its Cartesian time stands in.
        self._home_steps_estimate = self._steps(_move_time(last, np.array(HOME_TCP_M), config.approach_speed_mps))
        self.settle_steps = self._steps(config.settle_s)
        self.stats = RunStats(steps_planned=sum(self._steps(s.duration_s) for s in self.trajectory.segments)
                              + (self._steps(self.recovery.duration_s) if self.recovery else 0)
                              + self._home_steps_estimate + self.settle_steps)
        self._abort_reason: str | None = None
        self._gen = self._run()

    def _steps(self, duration_s: float) -> int:
        return max(1, math.ceil(duration_s / self.dt_s - 1e-9)) if duration_s > 0 else 0

    # --- driving -------------------------------------------------------------------------------------
    def start(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> Request | None:
        """First request, from the joint state the run starts at."""
        self.controller.reset(q_rad)
        next(self._gen)
        return self._send((q_rad, dq_rad_s))

    def send_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray) -> Request | None:
        """The joint state after the last Torque; returns the next request (None: the run has ended)."""
        return self._send((q_rad, dq_rad_s))

    def send_gripper(self, success: bool) -> Request | None:
        """The outcome of the last Gripper command; returns the next request."""
        return self._send(bool(success))

    def abort(self, reason: str) -> None:
        """Stop the motion at the next joint state: open the gripper, hold, end with `reason` as the failure."""
        if self.stats.failure is None and self._abort_reason is None:
            self._abort_reason = reason

    def _send(self, value: object) -> Request | None:
        try:
            return self._gen.send(value)
        except StopIteration:
            return None

    # --- the run itself ----------------------------------------------------------------------------------
    def _run(self) -> Generator[Request | None, object, None]:
        q, dq = yield None
        if self.recovery is not None:
            state = yield from self._play_joint(self._replanned(self.recovery, q), q, dq)
            if state is None:
                return
            q, dq = state
        segments = list(self.trajectory.segments)
        last_target = segments[0].sample(0.0)[0]
        while segments:
            segment = segments.pop(0)
            if segment.holds_cloth and not self.stats.grasp_success:
                # A missed grasp: nothing to carry. Straight up from where the TCP is, then home.
                self.stats.steps_done += sum(self._steps(s.duration_s) for s in [segment, *segments])
                segments = [retreat_after_miss(last_target, self.config)]
                self.stats.steps_planned += sum(self._steps(s.duration_s) for s in segments)
                continue
            state = yield from self._play(segment, q, dq)
            if state is None:
                return
            q, dq = state
            last_target = segment.sample(segment.duration_s)[0]
            if segment.event_at_end is Event.GRASP:
                self.stats.grasp_success = bool((yield Gripper(True)))
            elif segment.event_at_end is Event.RELEASE:
                yield Gripper(False)
        home = joint_move_home("home", q)
        self.stats.steps_planned += self._steps(home.duration_s) - self._home_steps_estimate
        state = yield from self._play_joint(home, q, dq)
        if state is None:
            return
        q, dq = state
        self.stats.phase = "settle"
        yield from self._hold(q, dq, self.settle_steps)

    def _replanned(self, move: JointMove, q: np.ndarray) -> JointMove:
        """`move` planned again from the joint posture the run actually starts at."""
        again = joint_move_home(move.name, q)
        self.stats.steps_planned += self._steps(again.duration_s) - self._steps(move.duration_s)
        return again

    def _play(self, segment: Segment, q: np.ndarray,
              dq: np.ndarray) -> Generator[Request | None, object, tuple[np.ndarray, np.ndarray] | None]:
        """Track one segment; returns the last joint state, or None after an abort (the arm then held)."""
        self.stats.phase = segment.name
        for i in range(self._steps(segment.duration_s)):
            pos, vel, acc = segment.sample(min((i + 1) * self.dt_s, segment.duration_s))
            try:
                if self._abort_reason is not None:
                    raise _Aborted(self._abort_reason)
                tau = self.controller.compute(q, dq, pos, vel, acc, self.trajectory.R_world_tcp)
            except (TrackingError, JointLimitError, _Aborted) as exc:
                self.stats.failure, self.stats.failed_phase = f"{segment.name}: {exc}", segment.name
                yield from self._hold_after_abort(q, dq)
                return None
            self.stats.errors_m.append(self.controller.last_position_error_m)
            self.stats.steps_done += 1
            self.stats.steps_per_phase[segment.name] = self.stats.steps_per_phase.get(segment.name, 0) + 1
            q, dq = yield _request(tau)
        return q, dq

    def _play_joint(self, move: JointMove, q: np.ndarray,
                    dq: np.ndarray) -> Generator[Request | None, object, tuple[np.ndarray, np.ndarray] | None]:
        """Follow a joint-space move, then check that no joint is left within the limit margin; returns the last
        joint state, or None after an abort (the arm then held). Its end becomes the nullspace posture."""
        self.stats.phase = move.name
        try:
            for i in range(self._steps(move.duration_s)):
                if self._abort_reason is not None:
                    raise _Aborted(self._abort_reason)
                reference = move.sample(min((i + 1) * self.dt_s, move.duration_s))
                tau = self.controller.joint_torque(q, dq, *reference)
                self.stats.steps_done += 1
                self.stats.steps_per_phase[move.name] = self.stats.steps_per_phase.get(move.name, 0) + 1
                q, dq = yield _request(tau)
            self.controller.check_clear_of_margin(q)
        except (JointLimitError, TrackingError, _Aborted) as exc:  # TrackingError: external mode's monitoring
            self.stats.failure, self.stats.failed_phase = f"{move.name}: {exc}", move.name
            yield from self._hold_after_abort(q, dq)
            return None
        self.controller.set_posture(move.q_end_rad)
        return q, dq

    def _hold_after_abort(self, q: np.ndarray, dq: np.ndarray) -> Generator[Request | None, object, None]:
        self.controller.start_hold()
        yield Gripper(False)
        self.stats.phase = "abort_hold"
        yield from self._hold(q, dq, self._steps(ABORT_HOLD_S))

    def _hold(self, q: np.ndarray, dq: np.ndarray, steps: int) -> Generator[Request | None, object, None]:
        self.controller.start_hold()
        for _ in range(steps):
            self.stats.steps_done += 1
            q, dq = yield _request(self.controller.hold_torque(q, dq))


def _request(command: np.ndarray | PoseTarget) -> Torque | PoseTarget:
    """The controller's answer as a request: torques (internal mode) or the pose target (external mode)."""
    return command if isinstance(command, PoseTarget) else Torque(command)


class _Aborted(RuntimeError):
    """Raised inside the run when abort() was called."""
