"""The cross-validated oracle headroom of a primitive parameter: what choosing it per state could gain.

From every state every value is run twice, the second run perturbed (the replicate). The best value of each
state is read off the first runs and scored on the replicate, so an oracle that only picks out the first runs'
noise gains nothing:

    H = mean over states of replicate[s, argmax_v first[s, v]]  -  mean over states of replicate[s, v*]

where v* = argmax_v mean_s first[s, v] is the best single fixed value, chosen on the first runs too. With no
state dependence H is about zero (slightly negative: the per-state choice is noisier than the pooled one); with
a best value that moves with the state H is how much a policy choosing it could gain over the best fixed value.
The interval is a percentile bootstrap over cloths (several states of one cloth are resampled together), with
v* re-chosen in every resample. numpy only: the bench (bench/adaptation_headroom.py) and the tests import it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class HeadroomResult:
    """The headroom of one parameter on one state distribution; gains in the inputs' units (the bench: pp)."""

    headroom: float
    """H: the oracle's replicate gain minus the best fixed value's."""
    low: float
    """Lower end of the bootstrap interval of H over cloths."""
    high: float
    """Upper end."""
    oracle: float
    """Mean replicate gain at each state's first-run best value."""
    fixed: float
    """Mean replicate gain at the best fixed value (chosen on the first runs)."""
    best_fixed_index: int
    """v*: the value with the highest mean first-run gain."""
    first_means: tuple[float, ...]
    """(V,) mean first-run gain per value."""
    replicate_means: tuple[float, ...]
    """(V,) mean replicate gain per value."""
    best_counts: tuple[int, ...]
    """(V,) how many states' first runs were best at each value (ties go to the lowest index)."""
    replicate_abs_diff: float
    """Mean |first - replicate| over every state and value: how much the perturbation moves one run."""
    states: int
    cloths: int


def _cloth_sums(first: np.ndarray, replicate: np.ndarray, cloth_of_state: np.ndarray,
                chosen: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per cloth (C rows): summed first (C, V), summed replicate (C, V), summed replicate at the chosen values (C,;
    `chosen` (S,) value indices, default the oracle's: each state's first-run best), states (C,)."""
    _, cloth_index = np.unique(cloth_of_state, return_inverse=True)
    cloths = int(cloth_index.max()) + 1
    best = np.argmax(first, axis=1) if chosen is None else chosen
    oracle = replicate[np.arange(len(first)), best]
    first_sum = np.zeros((cloths, first.shape[1]))
    replicate_sum = np.zeros_like(first_sum)
    np.add.at(first_sum, cloth_index, first)
    np.add.at(replicate_sum, cloth_index, replicate)
    return (first_sum, replicate_sum, np.bincount(cloth_index, weights=oracle, minlength=cloths),
            np.bincount(cloth_index, minlength=cloths).astype(float))


def _headroom_of_weights(weights: np.ndarray, first_sum: np.ndarray, replicate_sum: np.ndarray,
                         oracle_sum: np.ndarray, count: np.ndarray) -> np.ndarray:
    """H for each row of (B, C) cloth weights (how often each cloth is drawn): (B,)."""
    states = weights @ count
    fixed_index = np.argmax(weights @ first_sum, axis=1)
    fixed = (weights @ replicate_sum)[np.arange(len(weights)), fixed_index]
    return (weights @ oracle_sum - fixed) / states


def headroom(first: np.ndarray, replicate: np.ndarray, cloth_of_state: np.ndarray | list,
             rng: np.random.Generator, resamples: int = BOOTSTRAP_RESAMPLES,
             confidence: float = CONFIDENCE) -> HeadroomResult:
    """The headroom of (S, V) first-run and replicate gains (state s, value v), with a bootstrap over the cloths
    `cloth_of_state` (S,) names (any hashable labels), `resamples` draws of `rng`. Every entry must be finite:
    drop a state with a failed run before calling."""
    first, replicate = np.asarray(first, dtype=float), np.asarray(replicate, dtype=float)
    cloth_of_state = np.asarray(cloth_of_state)
    if first.ndim != 2 or first.shape != replicate.shape or first.shape[1] < 1:
        raise ValueError(f"first {first.shape} and replicate {replicate.shape} must be the same (states, values) shape")
    if len(first) < 1 or cloth_of_state.shape != (len(first),):
        raise ValueError(f"cloth_of_state has shape {cloth_of_state.shape}; expected ({len(first)},), one per state")
    if not (np.all(np.isfinite(first)) and np.all(np.isfinite(replicate))):
        raise ValueError("first and replicate must be finite: drop the states whose runs failed")
    if not 0.0 < confidence < 1.0 or resamples < 1:
        raise ValueError(f"confidence {confidence} must be in (0, 1) and resamples {resamples} >= 1")
    sums = _cloth_sums(first, replicate, cloth_of_state)
    cloths = len(sums[3])
    estimate = float(_headroom_of_weights(np.ones((1, cloths)), *sums)[0])
    weights = rng.multinomial(cloths, np.full(cloths, 1.0 / cloths), size=resamples).astype(float)
    draws = _headroom_of_weights(weights, *sums)
    tail = 100.0 * (1.0 - confidence) / 2.0
    best = np.argmax(first, axis=1)
    fixed_index = int(np.argmax(first.mean(axis=0)))
    return HeadroomResult(
        headroom=estimate, low=float(np.percentile(draws, tail)), high=float(np.percentile(draws, 100.0 - tail)),
        oracle=float(replicate[np.arange(len(first)), best].mean()), fixed=float(replicate[:, fixed_index].mean()),
        best_fixed_index=fixed_index, first_means=tuple(float(m) for m in first.mean(axis=0)),
        replicate_means=tuple(float(m) for m in replicate.mean(axis=0)),
        best_counts=tuple(int(c) for c in np.bincount(best, minlength=first.shape[1])),
        replicate_abs_diff=float(np.abs(first - replicate).mean()), states=len(first), cloths=cloths)


@dataclass(frozen=True)
class ChoiceResult:
    """How well a chooser's per-state values score on the replicate, against the best fixed value (pp)."""

    captured: float
    """Mean replicate gain at the chosen values minus the best fixed value's (chosen on the first runs)."""
    low: float
    high: float
    """The bootstrap interval of `captured` over cloths (v* re-chosen in every resample)."""
    headroom: float
    """H on the same states: what the oracle captures."""
    chosen_counts: tuple[int, ...]
    """(V,) how many states the chooser gave each value."""
    rank_correlation: float
    """Mean over states of the Spearman correlation of the chooser's scores with the mean of both runs' gains
    (NaN where a state's scores or gains are all equal)."""


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks with ties given their mean rank."""
    _, inverse, counts = np.unique(x, return_inverse=True, return_counts=True)
    starts = np.cumsum(counts) - counts
    return (starts + (counts - 1) / 2.0)[inverse]


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = _ranks(a), _ranks(b)
    if ra.std() == 0.0 or rb.std() == 0.0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def choice(first: np.ndarray, replicate: np.ndarray, cloth_of_state: np.ndarray | list, scores: np.ndarray,
           rng: np.random.Generator, resamples: int = BOOTSTRAP_RESAMPLES,
           confidence: float = CONFIDENCE) -> ChoiceResult:
    """Score a chooser (a policy's Q3) on the headroom's states: `scores` (S, V) are its values of each value at
    each state (it chooses the argmax); the rest as in `headroom`. A chooser that picks each state's best value
    captures about H; one that picks a constant captures at most zero (the best fixed value is the best constant
    on the first runs)."""
    first, replicate, scores = (np.asarray(x, dtype=float) for x in (first, replicate, scores))
    if scores.shape != first.shape:
        raise ValueError(f"scores {scores.shape} must have the gains' (states, values) shape {first.shape}")
    base = headroom(first, replicate, cloth_of_state, np.random.default_rng(0), resamples=1)
    chosen = np.argmax(scores, axis=1)
    # scored as the oracle is, with the chooser's values in place of the first runs' best
    sums = _cloth_sums(first, replicate, np.asarray(cloth_of_state), chosen)
    cloths = len(sums[3])
    estimate = float(_headroom_of_weights(np.ones((1, cloths)), *sums)[0])
    weights = rng.multinomial(cloths, np.full(cloths, 1.0 / cloths), size=resamples).astype(float)
    draws = _headroom_of_weights(weights, *sums)
    tail = 100.0 * (1.0 - confidence) / 2.0
    mean_gain = (first + replicate) / 2.0
    corr = [_spearman(scores[i], mean_gain[i]) for i in range(len(first))]
    corr = [c for c in corr if np.isfinite(c)]
    return ChoiceResult(captured=estimate, low=float(np.percentile(draws, tail)),
                        high=float(np.percentile(draws, 100.0 - tail)), headroom=base.headroom,
                        chosen_counts=tuple(int(c) for c in np.bincount(chosen, minlength=first.shape[1])),
                        rank_correlation=float(np.mean(corr)) if corr else float("nan"))
