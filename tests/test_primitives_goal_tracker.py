"""primitives_node's goal bookkeeping without ROS (qdp_primitives.core.goal_tracker): who may start, which joint
states a run answers in each mode, when statuses and targets are due, the timeouts and how a goal ends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qdp_common.core.robot import HOME_Q
from qdp_common.workspace import Workspace
from qdp_primitives.core.goal_tracker import GoalTracker, Outcome, WaitingGoal, admission_error
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import PrimitiveGoal
from qdp_primitives.core.reference import ReferenceConfig
from qdp_primitives.core.stepper import ExecutionConfig, PrimitiveRun

from arm_util import impedance_controller

MS = 1_000_000


def _tracker(coverage_before: float = math.nan, wall: float = 100.0) -> GoalTracker:
    config = load_primitives_config()
    goal = PrimitiveGoal("pick_and_place", np.array([0.5, 0.1, 0.0]), np.array([0.5, -0.1, 0.0]),
                         lift_height_m=0.1, duration_s=10.0)
    run = PrimitiveRun(goal, config.primitives, Workspace(), impedance_controller(config=config.impedance),
                       np.array(HOME_Q))
    return GoalTracker("g1", run, coverage_before, wall)


def test_a_goal_is_taken_only_when_the_node_is_free_and_the_state_usable_at_the_sims_step() -> None:
    assert admission_error(None, None, None, False, 0.001, 0.001) is None
    assert admission_error(None, None, None, False, None, 0.001) is None  # no sim heard: nothing to compare
    busy = admission_error(_tracker(), None, None, False, 0.001, 0.001)
    assert busy.startswith("busy: executing goal g1 (start, 0 % done)")
    waiting = admission_error(None, WaitingGoal("g0", 100.0), None, False, 0.001, 0.001)
    assert waiting.startswith("busy: goal g0 waits for the robot's first joint state")
    assert admission_error(None, None, "no panda_joint4", False, 0.001, 0.001) == \
        "the robot's joint state is unusable: no panda_joint4"
    step = admission_error(None, None, None, False, 0.004, 0.001)
    assert "the sim steps 4 ms per command but node.control_period_s is 1 ms" in step
    assert admission_error(None, None, None, True, 0.004, 0.001) is None  # external: the robot's controller steps


def test_a_goal_before_the_first_joint_state_waits_for_it_up_to_the_state_timeout() -> None:
    execution = ExecutionConfig(state_timeout_s=2.0)
    waiting = WaitingGoal("g0", 100.0)
    assert waiting.expired(102.0, execution) is None
    assert waiting.expired(102.1, execution) == ("no joint state from the robot within 2.0 s of the goal (is "
                                                 "sim_node running?)")


def test_lockstep_skips_old_states_and_counts_a_newer_one_as_a_resync() -> None:
    t = _tracker()
    t.sent_torque(10 * MS, MS)
    assert not t.lockstep_due(10 * MS)
    assert t.lockstep_due(11 * MS) and t.resyncs == 0
    t.sent_torque(11 * MS, MS)
    assert t.lockstep_due(14 * MS) and t.resyncs == 1


def test_the_stream_answers_once_a_period_counts_late_targets_and_aborts_on_a_stall() -> None:
    ref = ReferenceConfig(rate_hz=100.0, max_gap_s=0.05)
    t = _tracker()
    q, dq = np.array(HOME_Q), np.zeros(7)
    t.run.start(q, dq)
    t.sent_target(0, 10 * MS, None)
    assert (t.expected_ns, t.targets) == (10 * MS - MS // 2, 1)
    assert not t.stream_due(5 * MS, ref)
    assert t.stream_due(10 * MS, ref) and t.late_targets == 0
    t.sent_target(10 * MS, 10 * MS, 12 * MS)  # after a wait, the newest state's stamp counts
    assert t.last_target_ns == 12 * MS
    assert t.stream_due(30 * MS, ref) and t.late_targets == 1
    t.run.send_state(q, dq)
    assert t.run.stats.failure is None
    assert t.stream_due(70 * MS, ref)
    t.run.send_state(q, dq)  # the run takes the abort at its next state: the gripper opens, the arm holds
    assert "the reference stream stalled: 0.058 s of robot time" in t.run.stats.failure


def test_a_running_status_is_due_once_per_status_period() -> None:
    t = _tracker()
    assert t.progress_due(0, 0.5)
    assert not t.progress_due(499 * MS, 0.5)
    assert t.progress_due(500 * MS, 0.5)


def test_states_reach_the_run_only_while_no_gripper_answer_is_awaited_and_a_stale_answer_is_dropped() -> None:
    t = _tracker()
    assert t.take_state(101.0) and t.last_state_wall == 101.0
    old = t.gripper_sent("franka_gripper/grasp", 102.0)
    assert not t.take_state(102.5) and t.last_state_wall == 102.5
    new = t.gripper_sent("franka_gripper/move", 103.0)
    assert not t.gripper_answered(old)
    assert t.gripper_answered(new) and t.gripper_since is None
    t.ended(2 * MS, 104.0)
    assert not t.take_state(105.0)


def test_the_first_state_starts_the_motion_and_takes_the_coverage_measured_before_it() -> None:
    t = _tracker()
    t.begin(50 * MS, 101.0, None)
    t.late_coverage(60 * MS, 0.4)  # measured after the motion began: not the coverage before
    assert math.isnan(t.coverage_before)
    t.late_coverage(40 * MS, 0.3)
    assert t.coverage_before == 0.3 and (t.start_ns, t.start_wall) == (50 * MS, 101.0)
    t2 = _tracker(coverage_before=0.2)
    t2.begin(0, 101.0, 0.9)
    assert t2.coverage_before == 0.2


def test_a_goal_ends_on_a_coverage_measured_after_the_motion_or_when_the_wait_runs_out() -> None:
    t = _tracker()
    assert t.outcome((0, 0.5), 100.0, 5.0) is None  # still running
    t.take_state(110.0)
    t.ended(1000 * MS, 110.0)
    assert t.outcome((900 * MS, 0.5), 112.0, 5.0) is None  # measured before the end: wait
    assert t.outcome((1000 * MS, 0.6), 112.0, 5.0) == Outcome(False, "", 0.6)
    assert t.outcome((900 * MS, 0.5), 114.9, 5.0) is None  # the wait counts from the last state
    late = t.outcome((900 * MS, 0.5), 115.1, 5.0)
    assert late.failed is False and late.reason == "no coverage measured after the primitive"
    assert math.isnan(late.coverage_after)
    t.run.start(np.array(HOME_Q), np.zeros(7))
    t.run.abort("cancelled by the test")
    t.run.send_state(np.array(HOME_Q), np.zeros(7))
    assert t.outcome((1000 * MS, 0.6), 112.0, 5.0) == Outcome(True, "approach: cancelled by the test", 0.6)


def test_a_silent_gripper_or_robot_fails_the_goal_with_the_phase_and_the_timeout() -> None:
    execution = ExecutionConfig(state_timeout_s=2.0, gripper_timeout_s=1.0)
    t = _tracker(wall=100.0)
    assert t.overdue(101.9, execution) is None
    assert t.overdue(102.1, execution) == ("start: no joint state from the robot for 2.0 s (sim_node stopped or "
                                           "died mid-primitive); the motion was abandoned")
    t.gripper_sent("franka_gripper/grasp", 102.0)
    assert t.overdue(102.9, execution) is None  # awaiting the gripper: its own timeout counts
    assert t.overdue(103.1, execution).startswith("start: franka_gripper/grasp did not answer within 1.0 s")
    t.ended(0, 104.0)
    assert t.overdue(200.0, execution) is None


@pytest.mark.parametrize("external", [False, True])
def test_the_end_line_names_the_coverage_the_grasp_and_in_external_mode_the_stream(external: bool) -> None:
    t = _tracker(coverage_before=0.25)
    t.begin(0, 100.0, None)
    for k in range(3):
        t.sent_target(k * 10 * MS, 10 * MS, None)
    t.ended(1000 * MS, 102.0)
    line = t.summary(True, "", 0.5, external)
    assert line.startswith("goal g1 SUCCEEDED: coverage 0.250 -> 0.500, grasp missed, tracking rms 0.00 mm; ")
    assert "over 1.000 s of sim time in 2.00 s of wall time, 0 resyncs" in line
    assert ("; 3 pose targets at 3.0 Hz of robot time, 0 late" in line) == external
