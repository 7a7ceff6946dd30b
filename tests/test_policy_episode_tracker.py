"""policy_node's episode bookkeeping without ROS (qdp_policy.core.episode_tracker): the target coverage is judged on
the camera's measurement of the state after the last goal only; the end waits for that measurement and is given
once, with the start and final coverage the camera saw; the value rule's stop; a resumed episode; the rule passed in
at each call."""

from __future__ import annotations

import math

import pytest

from qdp_policy.core.deploy import ACCEPTED, FAILED, RUNNING, SUCCEEDED
from qdp_policy.core.episode_tracker import EpisodeTracker
from qdp_policy.core.stop import MAX_INTERACTIONS, NO_GAIN_EXPECTED, TARGET_COVERAGE, StopRule

RULE = StopRule(3, 0.95, None)


def run_goal(t: EpisodeTracker, k: int, end_ns: int, state: int = SUCCEEDED) -> None:
    goal = t.start_goal()
    assert goal == f"ep/{k:03d}" and t.progress.in_flight == goal
    t.on_status(goal, ACCEPTED, end_ns - 2)
    t.on_status(goal, RUNNING, end_ns - 1)
    assert t.on_status(goal, state, end_ns)


def test_the_target_counts_on_the_camera_s_measurement_after_the_last_goal() -> None:
    t = EpisodeTracker("ep", 0.25)
    assert t.wants_image and t.end_reason(RULE) is None
    assert t.observe(0.40, 100)
    assert not t.wants_image and t.coverage_start == 0.40
    run_goal(t, 0, 200)
    assert t.observe(0.97, 150) is False  # taken during the goal: not the state after it
    assert t.wants_image and t.end_reason(RULE) is None and t.end(RULE) is None
    assert t.observe(0.97, 201)
    assert t.end_reason(RULE) == TARGET_COVERAGE
    end = t.end(RULE)
    assert end is not None and (end.reason, end.interactions, end.coverage_start, end.coverage_final) == (
        TARGET_COVERAGE, 1, 0.40, 0.97)
    assert "coverage 0.970 >= target 0.95" in end.detail and math.isnan(end.q_greedy) and math.isnan(end.q_threshold)
    assert t.end(RULE) is None  # given once


def test_a_high_coverage_before_the_last_goal_does_not_end_the_episode() -> None:
    t = EpisodeTracker("ep", 0.25)
    t.observe(0.40, 100)
    run_goal(t, 0, 200)
    t.observe(0.96, 201)
    run_goal(t, 1, 300, FAILED)  # the measured 0.96 is of the state before this goal
    assert t.end_reason(RULE) is None
    t.observe(0.60, 301)
    assert t.end_reason(RULE) is None and t.coverage == 0.60


def test_the_budget_ends_the_episode_once_its_final_state_is_measured() -> None:
    t = EpisodeTracker("ep", 0.25)
    t.observe(0.30, 10)
    for k in range(3):
        run_goal(t, k, 100 * (k + 1))
        if k < 2:
            t.observe(0.5, 100 * (k + 1) + 1)
    assert t.end_reason(RULE) == MAX_INTERACTIONS
    assert t.end(RULE) is None  # the final state is not measured yet: no image of it for the record
    t.observe(0.55, 301)
    end = t.end(RULE)
    assert (end.reason, end.interactions, end.coverage_final) == (MAX_INTERACTIONS, 3, 0.55)


def test_the_value_rule_ends_the_episode_without_the_move() -> None:
    rule = StopRule(3, 0.95, -2.0)
    t = EpisodeTracker("ep", 0.25)
    t.observe(0.30, 10)
    assert t.stop_before_moving(rule, -1.5) is None and t.end_reason(rule) is None
    assert t.stop_before_moving(rule, -2.5) == NO_GAIN_EXPECTED
    end = t.end(rule)
    assert (end.reason, end.interactions, end.q_greedy, end.q_threshold) == (NO_GAIN_EXPECTED, 0, -2.5, -2.0)
    assert end.coverage_start == end.coverage_final == 0.30


def test_a_resumed_episode_has_no_start_coverage_and_the_rule_is_read_at_each_call() -> None:
    t = EpisodeTracker("ep", 0.25)
    t.on_status("other/000", SUCCEEDED, 50)  # another episode's goal: not counted
    t.on_status("ep/000", SUCCEEDED, 100)  # replayed from the status history after a restart
    assert t.progress.done == 1 and t.wants_image
    t.observe(0.9, 101)
    assert math.isnan(t.coverage_start)
    assert t.end_reason(RULE) is None
    assert t.end_reason(StopRule(3, 0.85, None)) == TARGET_COVERAGE  # a lowered target applies at once
    assert t.end_reason(StopRule(1, None, None)) == MAX_INTERACTIONS
    assert math.isnan(t.end(StopRule(1, None, None)).coverage_start)


@pytest.mark.parametrize("area", [0.0, -1.0, math.nan])
def test_the_flat_area_must_be_positive(area: float) -> None:
    with pytest.raises(ValueError, match="flat cloth area must be positive"):
        EpisodeTracker("ep", area)
