"""The statistics of evaluations: per-cloth pairing, mean ± standard error, and the verdicts against a target.

Every method of an evaluation starts from the same seeded cloths, so two methods are compared cloth by cloth:
the cloths both evaluated (same set and index) are paired and the difference is taken per cloth, which removes
most of the cloth-to-cloth spread. Uncertainties are standard errors of the mean over cloths (ddof 1).
qdp_evaluate, qdp_compare and qdp_report use these functions; the verdicts are defined in the docstring of
qdp_policy.tools.results, whose page cites it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from qdp_policy.core.episodes import Episode
from qdp_policy.core.stop import StopRule, truncate

Cloth = tuple[str, int]
"""An evaluation cloth: (set, index)."""

METRICS: dict[str, Callable[[Episode], float]] = {
    "improvement": lambda e: e.improvement,
    "final": lambda e: e.final,
    "max": lambda e: e.max_coverage,
}
"""What is compared per cloth: the improvement (max - start, the paper's), the final coverage (what a person
running the robot keeps), the max coverage."""


def standard_error(values: np.ndarray) -> float:
    """Standard error of the mean of `values` (ddof 1; NaN for fewer than two)."""
    return float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else float("nan")


def format_pm(mean: float, se: float, fmt: str = "+.3f") -> str:
    """'mean ± se' (the SE with one decimal for a `.1f` mean, else three); the mean alone where the SE is NaN."""
    se_fmt = ".1f" if fmt.endswith(".1f") else ".3f"
    return f"{mean:{fmt}} ± {se:{se_fmt}}" if np.isfinite(se) else f"{mean:{fmt}}"


def metric(name: str) -> Callable[[Episode], float]:
    if name not in METRICS:
        raise ValueError(f"unknown claim metric {name!r}; allowed: {sorted(METRICS)}")
    return METRICS[name]


def by_cloth(episodes: Sequence[Episode], name: str = "improvement") -> dict[Cloth, float]:
    """Metric `name` of each episode, keyed by its cloth."""
    value = metric(name)
    return {(e.cloth_set, e.index): value(e) for e in episodes}


@dataclass(frozen=True)
class Paired:
    """Two methods' metric on the cloths both evaluated, sorted by (set, index)."""

    cloths: list[Cloth]
    a: np.ndarray
    """(n,) float64 A's metric per cloth."""
    b: np.ndarray

    @property
    def diff(self) -> np.ndarray:
        """(n,) A - B per cloth."""
        return self.a - self.b


def pair(a: Sequence[Episode], b: Sequence[Episode], name: str = "improvement") -> Paired:
    """A's and B's metric `name` on every cloth both evaluated (possibly none)."""
    va, vb = by_cloth(a, name), by_cloth(b, name)
    cloths = sorted(set(va) & set(vb))
    return Paired(cloths, np.array([va[k] for k in cloths], float), np.array([vb[k] for k in cloths], float))


def paired_pp(a: Sequence[Episode], b: Sequence[Episode], name: str = "improvement"
              ) -> tuple[float, float, int, int]:
    """(mean, standard error) of a - b in metric `name` [pp] over the cloths both ran; a better on k of n."""
    p = pair(a, b, name)
    if len(p.cloths) < 2:
        raise ValueError(f"a claim needs two or more cloths evaluated by both methods, found {len(p.cloths)}")
    diff = p.diff * 100
    return float(diff.mean()), standard_error(diff), int((diff > 0).sum()), len(p.cloths)


def pooled(group_a: list[list[Episode]], group_b: list[list[Episode]]) -> list[dict]:
    """Per cloth that every run of both groups evaluated: mean improvement over A's runs - mean over B's; one row
    per cloth set (sorted) and, when there are several, one for all of them."""
    if not group_a or not group_b:
        raise ValueError("--pool needs at least one run on each side of 'vs': A1 [A2 ...] vs B1 [B2 ...]")
    runs = [by_cloth(eps) for eps in group_a + group_b]
    keys = sorted(set.intersection(*(set(r) for r in runs)))
    if not keys:
        raise ValueError("no cloth (set and index) was evaluated by every pooled run: nothing to pool")
    a = np.array([[r[k] for k in keys] for r in runs[:len(group_a)]]).mean(axis=0)
    b = np.array([[r[k] for k in keys] for r in runs[len(group_a):]]).mean(axis=0)
    sets = sorted({k[0] for k in keys})
    rows = []
    for name in sets + (["all"] if len(sets) > 1 else []):
        sel = np.array([name == "all" or k[0] == name for k in keys])
        diff = a[sel] - b[sel]
        rows.append({"set": name, "cloths": int(sel.sum()), "a_mean": float(a[sel].mean()),
                     "b_mean": float(b[sel].mean()), "diff_mean": float(diff.mean()), "diff_se": standard_error(diff),
                     "diff_median": float(np.median(diff)), "a_better": int((diff > 0).sum())})
    return rows


def theta_counts(episodes: list[Episode]) -> dict[float, int]:
    """How often each parameter value was chosen (the `thetas` column of episodes.csv)."""
    values, counts = np.unique(np.concatenate([e.thetas for e in episodes if e.thetas is not None]), return_counts=True)
    return {float(v): int(c) for v, c in zip(values, counts)}


@dataclass(frozen=True)
class MethodStats:
    """One method's episodes on one cloth set (or several): means, and standard errors where named."""

    method: str
    cloth_set: str
    cloths: int
    start: float
    max_mean: float
    max_se: float
    improvement_mean: float
    improvement_se: float
    final_mean: float
    moves_to_max: float


def method_stats(method: str, cloth_set: str, episodes: Sequence[Episode]) -> MethodStats:
    starts = np.array([e.coverages[0] for e in episodes])
    maxes = np.array([e.coverages.max() for e in episodes])
    finals = np.array([e.coverages[-1] for e in episodes])
    to_max = np.array([int(np.argmax(e.coverages)) for e in episodes])
    return MethodStats(method, cloth_set, len(episodes), float(starts.mean()), float(maxes.mean()),
                       standard_error(maxes), float((maxes - starts).mean()), standard_error(maxes - starts),
                       float(finals.mean()), float(to_max.mean()))


def verdict(mean: float, se: float, target: float) -> str:
    """A paired difference `mean` ± `se` [pp] against the target it should reach (qdp_policy.tools.results)."""
    low, level = mean - 2 * se, abs(mean) <= 2 * se
    if mean == 0 and se == 0:
        return "identical on every cloth"
    if low >= target:
        return "cleared"
    if level and target <= 0:
        return "level (within 2 SE of zero)" + ("" if mean >= target else ", mean below target")
    if mean >= target:
        return "mean above target, not cleared at 2 SE" + ("" if low > 0 else "; level with zero at 2 SE")
    if low > 0:
        return "above zero at 2 SE, below target"
    if level:
        return "level (within 2 SE of zero), below target"
    return "below zero at 2 SE"


def gap_verdict(mean: float, se: float, target: float) -> str:
    """max - final against an upper bound T [pp]: "met at 2 SE" when mean + 2 SE <= T; "mean within target, not at
    2 SE" when only the mean is; "not met" otherwise."""
    if mean + 2 * se <= target:
        return "met at 2 SE"
    return "mean within target, not at 2 SE" if mean <= target else "not met"


def stop_rule(episodes: list[Episode], threshold: float) -> dict:
    """The episodes as if the policy had stopped before its first move whose Q3 is below `threshold` (the moves
    before it are the same, so this needs no new run): final and max coverage, moves made, and the final
    coverage paired against running all the moves."""
    finals, maxes, made, full, stopped = [], [], [], [], 0
    for e in episodes:
        if e.q_values is None or np.isnan(e.q_values).any():
            raise ValueError(f"{e.method} cloth {e.index} has no Q-values of its moves (a method without them, or "
                             "an evaluation from before the q_values column)")
        n = min(len(e.q_values), len(e.coverages) - 1)
        cut = truncate(e.coverages, e.q_values, StopRule(max(n, 1), None, threshold))
        stopped += int(cut.moves < n)
        finals.append(cut.coverages[-1])
        maxes.append(cut.coverages.max())
        made.append(cut.moves)
        full.append(e.coverages[n])
    if not finals:
        raise ValueError("no episodes for the stop rule")
    diff = np.array(finals) - np.array(full)
    se = standard_error(diff)
    return {"threshold": threshold, "episodes": len(finals), "stopped": stopped, "moves_mean": float(np.mean(made)),
            "final_mean": float(np.mean(finals)), "max_mean": float(np.mean(maxes)),
            "full_final_mean": float(np.mean(full)), "final_diff_mean": float(diff.mean()), "final_diff_se": se,
            "better": int((diff > 1e-9).sum()), "worse": int((diff < -1e-9).sum())}
