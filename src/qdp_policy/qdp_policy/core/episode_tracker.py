"""One episode as policy_node follows it, ROS-free: its goals, the camera's coverage of each state between goals,
and when and why it ends (qdp_policy.core.stop.StopRule, the evaluator's rule).

A state is measured once no goal is in flight, from an image taken after the last goal ended (`observe`); the
target coverage is judged on that measurement only, never on an earlier state's. The episode's end is given once
(`end`): when the rule ends it, no goal is in flight and the final state is measured (so a recording holds an image
of it). The rule is passed in at each call, so a changed rule applies from the next call on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from qdp_policy.core.deploy import EpisodeProgress
from qdp_policy.core.stop import NO_GAIN_EXPECTED, StopRule


@dataclass(frozen=True)
class EpisodeEnd:
    """Why and how an episode ended (what policy/episode_end carries)."""

    episode_id: str
    reason: str
    """One of qdp_policy.core.stop.STOP_REASONS."""
    detail: str
    interactions: int
    coverage_start: float
    """The camera's coverage before the first goal (NaN: the node resumed the episode and did not see it)."""
    coverage_final: float
    """The camera's coverage after the last goal (the start's when no goal was sent)."""
    q_greedy: float
    """The Q3 of the move the value rule did not send (NaN: another reason)."""
    q_threshold: float
    """The value rule's threshold (NaN: the rule is off)."""


@dataclass
class EpisodeTracker:
    """The goals (EpisodeProgress), the camera's coverage and the end of episode `episode_id`."""

    episode_id: str
    flat_area_m2: float
    """The flat cloth's area C_max the coverage is a fraction of [m^2] (qdp_perception.core.camera_coverage)."""
    progress: EpisodeProgress = field(init=False)
    coverage_start: float = math.nan
    """The camera's coverage of the state before the first goal (NaN until measured, or when resumed)."""
    coverage: float = math.nan
    """The camera's coverage of the latest measured state."""
    coverage_stamp_ns: int = -1
    """Stamp of the image `coverage` was measured on [ns]."""
    value_stop_q: float | None = None
    """The Q3 of the decided move that the value rule did not send (the episode ends on it)."""
    ended: EpisodeEnd | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.flat_area_m2) and self.flat_area_m2 > 0):
            raise ValueError(f"flat cloth area must be positive, got {self.flat_area_m2} m^2")
        self.progress = EpisodeProgress(self.episode_id)

    def on_status(self, goal_id: str, state: int, stamp_ns: int) -> bool:
        """Take a goal's status into account; True when it ended a goal of this episode."""
        return self.progress.on_status(goal_id, state, stamp_ns)

    @property
    def measured(self) -> bool:
        """The state after the last goal (the start, before any) has its coverage."""
        return self.coverage_stamp_ns > self.progress.last_final_ns

    @property
    def wants_image(self) -> bool:
        """No goal is in flight and the state after the last goal is not measured yet."""
        return self.progress.in_flight is None and not self.measured

    def observe(self, coverage: float, stamp_ns: int) -> bool:
        """The camera's coverage of an image stamped `stamp_ns`; True when it measures the present state (no goal
        in flight, taken after the last goal ended)."""
        if self.progress.in_flight is not None or stamp_ns <= self.progress.last_final_ns:
            return False
        self.coverage, self.coverage_stamp_ns = float(coverage), stamp_ns
        if self.progress.done == 0 and math.isnan(self.coverage_start):
            self.coverage_start = self.coverage
        return True

    def start_goal(self) -> str:
        """The id of the next goal, marked in flight."""
        goal_id = self.progress.next_goal_id()
        self.progress.in_flight = goal_id
        return goal_id

    def stop_before_moving(self, rule: StopRule, q_greedy: float) -> str | None:
        """The reason not to send the decided move whose Q3 is `q_greedy` (the episode then ends), or None."""
        reason = rule.before_moving(q_greedy)
        if reason is not None:
            self.value_stop_q = q_greedy
        return reason

    def end_reason(self, rule: StopRule) -> str | None:
        """Why the episode is over, or None while it goes on (the target counts only on a measured state)."""
        if self.value_stop_q is not None:
            return NO_GAIN_EXPECTED
        return rule.before_deciding(self.progress.done, self.coverage if self.measured else math.nan)

    def end(self, rule: StopRule) -> EpisodeEnd | None:
        """The episode's end, once: when it is over, no goal is in flight and its final state is measured."""
        reason = self.end_reason(rule)
        if self.ended is not None or reason is None or self.progress.in_flight is not None or not self.measured:
            return None
        q = self.value_stop_q if self.value_stop_q is not None else math.nan
        self.ended = EpisodeEnd(
            episode_id=self.episode_id, reason=reason, detail=rule.describe(reason, q, self.coverage),
            interactions=self.progress.done, coverage_start=self.coverage_start, coverage_final=self.coverage,
            q_greedy=q, q_threshold=math.nan if rule.q_threshold is None else rule.q_threshold)
        return self.ended
