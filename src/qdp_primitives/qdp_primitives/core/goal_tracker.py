"""One goal as primitives_node follows it, ROS-free: whether it may start, which joint states its run answers, when
the next status and pose target are due, when it has failed for want of the robot, the gripper or the stream, and
how it ends.

The node turns messages into these calls and the answers into messages; the motion itself is the run's
(qdp_primitives.core.stepper.PrimitiveRun). Times are the robot's stamps [ns] (sim time in the sim) and a wall
clock [s] (time.monotonic), passed in so that a test can drive them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from qdp_primitives.core.primitives import PrimitiveGoal
from qdp_primitives.core.reference import ReferenceConfig
from qdp_primitives.core.stepper import ExecutionConfig, PrimitiveRun


def admission_error(running: GoalTracker | None, waiting: WaitingGoal | None, state_error: str | None,
                    external: bool, physics_time_step_s: float | None, control_period_s: float) -> str | None:
    """Why a new goal cannot be taken now (the REJECTED status's reason), or None when it can. `physics_time_step_s`:
    the sim's step as its `episode` reports it (None: not heard, or no sim). A goal taken before the robot's first
    joint state waits for it (WaitingGoal)."""
    if running is not None:
        stats = running.run.stats
        return (f"busy: executing goal {running.goal_id} ({stats.phase}, {100 * stats.progress:.0f} % done); "
                "send it again when that one has finished")
    if waiting is not None:
        return (f"busy: goal {waiting.goal_id} waits for the robot's first joint state; send it again when that one "
                "has finished")
    if state_error is not None:
        return f"the robot's joint state is unusable: {state_error}"
    if not external and physics_time_step_s is not None and abs(physics_time_step_s - control_period_s) > 1e-12:
        return (f"the sim steps {physics_time_step_s * 1e3:g} ms per command but node.control_period_s is "
                f"{control_period_s * 1e3:g} ms: run the sim at physics.time_step_s = node.control_period_s")
    return None


@dataclass(frozen=True)
class WaitingGoal:
    """A goal taken before the node has the robot's joint state (it has just started, or the robot has): it starts
    on the first joint state, or is REJECTED once `node.state_timeout_s` of wall time has passed without one. A
    robot streams its state unasked, so a restarted node takes its first goal as soon as the state reaches it."""

    goal_id: str
    since_wall: float
    goal: PrimitiveGoal | None = None
    """The validated goal, planned once the state is in."""
    handle: object | None = None
    """The node's own record of the goal (its future and action goal handle); opaque here."""

    def expired(self, wall: float, execution: ExecutionConfig) -> str | None:
        """The REJECTED reason once the wait is over, else None."""
        if wall - self.since_wall <= execution.state_timeout_s:
            return None
        return (f"no joint state from the robot within {execution.state_timeout_s} s of the goal (is sim_node "
                "running?)")


@dataclass(frozen=True)
class Outcome:
    """How a goal ended: the final status's state (failed: FAILED, else SUCCEEDED), its reason and the coverage
    measured after it (NaN: none came in time)."""

    failed: bool
    reason: str
    coverage_after: float


@dataclass
class GoalTracker:
    """The bookkeeping of the goal being executed, from ACCEPTED to its final status."""

    goal_id: str
    run: PrimitiveRun
    coverage_before: float
    """The latest coverage when the goal was accepted (NaN: none yet; the first one measured before the motion
    began is taken instead)."""
    last_state_wall: float
    """Wall time of the latest joint state taken [s]."""
    handle: object | None = None
    """The node's own record of the goal (its future and action goal handle); opaque here."""
    started: bool = False
    start_ns: int = 0
    start_wall: float = 0.0
    expected_ns: int = -1
    """Stamp of the next joint state the run answers: older ones (sent before the last command was applied) and,
    in external mode, those before the next stream period are skipped."""
    resyncs: int = 0
    """Lockstep: joint states newer than expected (the sim braked and ran on without this node)."""
    next_status_ns: int = 0
    gripper_since: float | None = None
    """Wall time the gripper's action was sent [s]; None when no gripper action is awaited."""
    gripper_action: str = ""
    end_ns: int | None = None
    """Stamp of the joint state the run ended on; None while it runs."""
    end_wall: float = 0.0
    last_target_ns: int | None = None
    targets: int = 0
    late_targets: int = 0

    # --- joint states in ----------------------------------------------------------------------------------------
    def take_state(self, wall: float) -> bool:
        """A joint state came: True when the run should see it (the goal runs and waits for no gripper)."""
        if self.end_ns is not None:
            return False
        self.last_state_wall = wall
        return self.gripper_since is None

    def begin(self, stamp_ns: int, wall: float, coverage: float | None) -> None:
        """The first joint state of the motion: it starts here."""
        self.started = True
        if math.isnan(self.coverage_before) and coverage is not None:
            self.coverage_before = coverage
        self.start_ns, self.start_wall = stamp_ns, wall

    def lockstep_due(self, stamp_ns: int) -> bool:
        """Internal mode: whether the run answers this joint state (an older one is skipped; a newer one than
        expected is a resync, answered)."""
        if stamp_ns < self.expected_ns:
            return False
        self.resyncs += stamp_ns > self.expected_ns
        return True

    def stream_due(self, stamp_ns: int, reference: ReferenceConfig) -> bool:
        """External mode: whether a stream period has passed since the last target, so the run answers this state;
        a gap longer than `reference.max_gap_s` of robot time aborts the run (the controller held the last
        target)."""
        if stamp_ns < self.expected_ns:
            return False
        if self.last_target_ns is not None:
            gap_ns = stamp_ns - self.last_target_ns
            self.late_targets += gap_ns > 1.5 * round(reference.period_s * 1e9)
            if gap_ns > reference.max_gap_s * 1e9:
                self.run.abort(f"the reference stream stalled: {gap_ns / 1e9:.3f} s of robot time without a target "
                               f"(reference.max_gap_s = {reference.max_gap_s} s); the robot's controller held the "
                               "last one")
        return True

    # --- commands out -------------------------------------------------------------------------------------------
    def sent_torque(self, stamp_ns: int, control_period_ns: int) -> None:
        """A torque answered the state stamped `stamp_ns`: the next state is due one control period later."""
        self.expected_ns = stamp_ns + control_period_ns

    def sent_target(self, stamp_ns: int, period_ns: int, latest_state_ns: int | None) -> None:
        """A pose target answered the state stamped `stamp_ns` (`latest_state_ns`: the newest state, later after a
        gripper wait). The next is due a stream period on, less a twentieth for the stamps' rounding."""
        self.expected_ns = stamp_ns + period_ns - period_ns // 20
        self.last_target_ns = max(stamp_ns, latest_state_ns) if latest_state_ns is not None else stamp_ns
        self.targets += 1

    def progress_due(self, stamp_ns: int, status_period_s: float) -> bool:
        """Whether a RUNNING status is due with the command answering `stamp_ns` (one per status period)."""
        if stamp_ns < self.next_status_ns:
            return False
        self.next_status_ns = stamp_ns + round(status_period_s * 1e9)
        return True

    def gripper_sent(self, action: str, wall: float) -> float:
        """The gripper's action `action` was sent; returns the token its answer must carry to count."""
        self.gripper_since, self.gripper_action = wall, action
        return wall

    def gripper_answered(self, token: float) -> bool:
        """The gripper answered the action sent with `token`: False when it comes too late (the goal timed out)."""
        if self.gripper_since != token:
            return False
        self.gripper_since = None
        return True

    # --- ending -------------------------------------------------------------------------------------------------
    def ended(self, stamp_ns: int, wall: float) -> None:
        """The run ended on the state stamped `stamp_ns`; the goal ends once a coverage after it is measured."""
        self.end_ns, self.end_wall = stamp_ns, wall

    def late_coverage(self, coverage_ns: int, coverage: float) -> None:
        """A coverage measured before the motion began that arrived after it began (in arm_container the goal and
        the first state can be handled before the measurement waiting in the executor)."""
        if self.started and math.isnan(self.coverage_before) and coverage_ns <= self.start_ns:
            self.coverage_before = coverage

    def outcome(self, coverage: tuple[int, float] | None, wall: float, coverage_wait_s: float) -> Outcome | None:
        """Once the run has ended: how the goal ends, given the latest (stamp [ns], coverage), when a coverage
        measured after the run's end is in or `coverage_wait_s` of wall time has passed; None: wait."""
        if self.end_ns is None:
            return None
        measured = coverage is not None and coverage[0] >= self.end_ns
        if not measured and wall - self.last_state_wall <= coverage_wait_s:
            return None
        failure = self.run.stats.failure
        reason = failure or ("" if measured else "no coverage measured after the primitive")
        return Outcome(failure is not None, reason, coverage[1] if measured else math.nan)

    def overdue(self, wall: float, execution: ExecutionConfig) -> str | None:
        """While the run goes on: the failure reason when the gripper or the robot has been silent too long."""
        if self.end_ns is not None:
            return None
        phase = self.run.stats.phase
        if self.gripper_since is not None:
            if wall - self.gripper_since > execution.gripper_timeout_s:
                return (f"{phase}: {self.gripper_action} did not answer within {execution.gripper_timeout_s} s "
                        "(sim_node or the gripper node gone?)")
            return None
        if wall - self.last_state_wall > execution.state_timeout_s:
            return (f"{phase}: no joint state from the robot for {execution.state_timeout_s} s (sim_node stopped or "
                    "died mid-primitive); the motion was abandoned")
        return None

    def summary(self, succeeded: bool, reason: str, coverage_after: float, external: bool) -> str:
        """The line the node logs when the goal ends."""
        stats = self.run.stats
        sim_s = ((self.end_ns or self.start_ns) - self.start_ns) / 1e9
        text = (f"goal {self.goal_id} {'SUCCEEDED' if succeeded else 'FAILED'}: coverage "
                f"{self.coverage_before:.3f} -> {coverage_after:.3f}, "
                f"grasp {'held' if stats.grasp_success else 'missed'}, "
                f"tracking rms {stats.tracking_rms_m * 1e3:.2f} mm{', ' + reason if reason else ''}; "
                f"{stats.steps_done} control steps over {sim_s:.3f} s of sim time in "
                f"{max(0.0, self.end_wall - self.start_wall):.2f} s of wall time, {self.resyncs} resyncs")
        if external:
            rate = self.targets / sim_s if sim_s > 0 else 0.0
            text += f"; {self.targets} pose targets at {rate:.1f} Hz of robot time, {self.late_targets} late"
        return text
