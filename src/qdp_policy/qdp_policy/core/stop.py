"""When an episode ends, ROS-free: the interaction budget, the target coverage, and the policy's own estimate that
no move is expected to help. policy_node and qdp_evaluate apply the same `StopRule`; `truncate` applies it to a
recorded episode (its coverages and the Q3 of each move), which gives what a live run with the rule would give:
the moves before the stop are the same moves.

The value rule reads the greedy move's Q3 (the theta-net's value of the move about to be made) in the training's
scaled reward units. Under the coverage-change reward (`sdqn.reward: coverage_change`) Q3 estimates
`reward_scale * (dC_1 + gamma dC_2 + ...)`, the discounted coverage still to be gained from this state on: below a
threshold, no move is expected to help and the episode stops before the move. Under the paper's coverage reward
Q3 estimates the coverage itself, not a gain, so the rule does not apply (`value_stop_problem`). The threshold is
chosen on training cloths (`choose_threshold`, from `qdp_evaluate --sets train` episodes), never on evaluation
cloths.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAX_INTERACTIONS = "max_interactions"
TARGET_COVERAGE = "target_coverage"
NO_GAIN_EXPECTED = "no_gain_expected"
FAILED = "failed"
STOP_REASONS = (MAX_INTERACTIONS, TARGET_COVERAGE, NO_GAIN_EXPECTED, FAILED)
"""Why an episode ended: its interactions were used up; the coverage reached the target; the greedy move's Q3 was
below the threshold; a move failed in a way that ends the episode (the evaluator's EpisodeFailed)."""


@dataclass(frozen=True)
class StopRule:
    """The rule: `max_interactions` moves at most; stop once a move has brought the coverage to `target_coverage`
    (None: no target); stop before a move whose Q3 is below `q_threshold` (None: the value rule is off)."""

    max_interactions: int = 10
    target_coverage: float | None = None
    q_threshold: float | None = None

    def __post_init__(self) -> None:
        if self.max_interactions < 1:
            raise ValueError(f"max_interactions must be 1 or more, got {self.max_interactions}")
        if self.target_coverage is not None and not 0.0 <= self.target_coverage <= 1.01:
            raise ValueError(f"target_coverage must be in [0, 1.01] or off, got {self.target_coverage}")
        if self.q_threshold is not None and not math.isfinite(self.q_threshold):
            raise ValueError(f"q_threshold must be a finite number or off, got {self.q_threshold}")

    def before_deciding(self, moves_done: int, coverage: float) -> str | None:
        """The reason to end before deciding another move (`moves_done` made so far, the coverage now), or None.
        The target counts after the first move (the start's coverage is the crumpling's)."""
        if moves_done >= self.max_interactions:
            return MAX_INTERACTIONS
        if self.target_coverage is not None and moves_done > 0 and coverage >= self.target_coverage:
            return TARGET_COVERAGE
        return None

    def before_moving(self, q_greedy: float) -> str | None:
        """The reason not to make the decided move, whose Q3 is `q_greedy` (NaN: a method without one), or None."""
        if self.q_threshold is not None and math.isfinite(q_greedy) and q_greedy < self.q_threshold:
            return NO_GAIN_EXPECTED
        return None

    def describe(self, reason: str, q_greedy: float = math.nan, coverage: float = math.nan) -> str:
        """A sentence for a log line or a report."""
        if reason == NO_GAIN_EXPECTED:
            return f"no move is expected to help (the greedy move's Q3 {q_greedy:.3f} < {self.q_threshold:g})"
        if reason == TARGET_COVERAGE:
            return f"the cloth is done (coverage {coverage:.3f} >= target {self.target_coverage:g})"
        if reason == MAX_INTERACTIONS:
            return f"all {self.max_interactions} interactions made"
        return "a move failed"


def rule_label(label: str, rule: StopRule, valued: bool) -> str:
    """An evaluation's method label with the rule's parts: `qdp(x)` -> `qdp(x, stop Q3 < T, target C)`; `valued`:
    the method has a Q3 (the value part applies to it)."""
    parts = ([f"stop Q3 < {rule.q_threshold:g}"] if rule.q_threshold is not None and valued else []) + (
        [f"target {rule.target_coverage:g}"] if rule.target_coverage is not None else [])
    if not parts:
        return label
    return f"{label[:-1]}, {', '.join(parts)})" if label.endswith(")") else f"{label}({', '.join(parts)})"


@dataclass(frozen=True)
class Truncated:
    """A recorded episode as the rule would have ended it."""

    moves: int
    """Moves made."""
    reason: str
    coverages: np.ndarray
    """(moves + 1,) the start and the coverage after each move made."""


def truncate(coverages: Sequence[float], q_values: Sequence[float], rule: StopRule,
             recorded_reason: str = MAX_INTERACTIONS) -> Truncated:
    """`rule` applied to an episode recorded with every move made (or with a rule that stopped no earlier):
    `coverages` from the start on, `q_values` the Q3 of each move made. `recorded_reason` is why the recording
    ended when the rule does not end it earlier."""
    cov = np.asarray(coverages, float)
    q = np.asarray(q_values, float)
    made = min(len(cov) - 1, len(q))
    for k in range(made + 1):
        reason = rule.before_deciding(k, float(cov[k]))
        if reason is None and k < made:
            reason = rule.before_moving(float(q[k]))
        if reason is not None:
            return Truncated(k, reason, cov[:k + 1])
    return Truncated(made, recorded_reason, cov[:made + 1])


@dataclass(frozen=True)
class ThresholdChoice:
    threshold: float
    final_mean: float
    max_mean: float
    moves_mean: float
    table: list[tuple[float, float, float, float]]
    """Every candidate as (threshold, mean final coverage, mean max coverage, mean moves made)."""


def choose_threshold(episodes: Sequence[tuple[Sequence[float], Sequence[float]]], max_interactions: int = 10,
                     target_coverage: float | None = None) -> ThresholdChoice:
    """The Q3 threshold that gives the highest mean final coverage over `episodes` ((coverages, q_values) of each,
    recorded with every move made, on training cloths). The candidates are the midpoints between consecutive
    distinct recorded Q3s and one below them all (the rule never fires), so each stops a different set of moves;
    among the best, the median candidate (the middle of the best range, not its edge)."""
    if not episodes:
        raise ValueError("choosing a stop threshold needs episodes (qdp_evaluate --sets train)")
    qs = np.unique(np.concatenate([np.asarray(q, float) for _, q in episodes]))
    qs = qs[np.isfinite(qs)]
    if qs.size == 0:
        raise ValueError("the episodes hold no Q3 of their moves (a method without one): no threshold to choose")
    candidates = [float(qs[0] - 1.0), *((qs[:-1] + qs[1:]) / 2).tolist()]
    table = []
    for t in candidates:
        rule = StopRule(max_interactions, target_coverage, round(t, 4))
        cut = [truncate(c, q, rule) for c, q in episodes]
        table.append((round(t, 4), float(np.mean([x.coverages[-1] for x in cut])),
                      float(np.mean([x.coverages.max() for x in cut])), float(np.mean([x.moves for x in cut]))))
    best = max(row[1] for row in table)
    top = [row for row in table if row[1] >= best - 1e-12]
    pick = top[(len(top) - 1) // 2]
    return ThresholdChoice(pick[0], pick[1], pick[2], pick[3], table)


def value_stop_problem(train_config: dict, where: str) -> str | None:
    """Why the value rule cannot be used with a checkpoint trained with `train_config` (its recorded config), or
    None. `where` names the checkpoint in the message."""
    sdqn = train_config.get("sdqn", {})
    if train_config.get("method", "qdp") != "qdp":
        return f"{where} is not a QDP policy (method {train_config.get('method')!r}): it has no Q3 to stop on"
    if sdqn.get("reward") != "coverage_change":
        return (f"{where} was trained on the {sdqn.get('reward')!r} reward: its Q3 estimates the coverage, not the "
                "coverage still to be gained, so the value stop rule does not apply (it needs sdqn.reward: "
                "coverage_change); turn it off")
    return None


def checkpoint_value_stop_problem(path: Path) -> str | None:
    """`value_stop_problem` of the checkpoint at `path` (reads its recorded training config)."""
    from qdp_policy.core.checkpoint import load_checkpoint  # deferred: torch

    return value_stop_problem(load_checkpoint(Path(path))["train_config"], str(path))
