"""Compare evaluations cloth by cloth, and describe the moves a policy made (`qdp_compare`).

    qdp_compare outputs/eval_a outputs/eval_b@fixed --moves

Every input is an evaluation's `episodes.csv` (or the --out directory holding it; the parts of a run split
with --first-index joined with `+`), optionally followed by `@PREFIX` to keep only the methods whose name
starts with PREFIX (needed when the file holds several). The first input is the base. For each other input,
the cloths both evaluated (same set and index, hence the same seeded start) are paired: the table gives the
mean and standard error of base - other in coverage improvement (max - start) and on how many cloths the
base did better. Paired differences remove most of the
cloth-to-cloth spread, which is far larger than the gaps between methods on 10 cloths.

`--moves` adds, per input, what its interactions did (from the `actions` column): how many placed within
`--short-m` of the pick, the median pick-to-place distance, the mean coverage gain of the short and the long
ones, how many distinct place points (1 cm grid) the policy used, how many places lay within `--edge-m` of the
edge of the workspace (config/sim.yaml's, or `--sim-config`'s: the box cut by the reach circle) and the place
point used most.

`--executor` adds, per input, what the executor saw (from the `moves.csv` beside each episodes.csv, which every
evaluation writes): grasps, the median and 90th percentile of the grasp distance (TCP to the nearest cloth node when
the gripper closed), the TCP's error at the grasp, the release error, the tracking error, aborted primitives,
failed moves home and rejected goals; and, against the base, the first moves: where an input's first move is
the base's (same cloth start, same pick, place and parameter), the gain of that one move, paired. With the same
policy in two executors (the fast gripper and `--with-arm`) that is the execution's own gap, before the
episodes' paths part.

`--stop-q T1,T2,...` cuts the base's episodes before the first move whose Q3 (recorded by qdp_evaluate in the
`q_values` column) is below each threshold, and reports the final and max coverage against making every move:
a stop rule read off the policy's own value, tried without a new run. `--choose-stop-q [--target-coverage C]`
chooses the threshold on training-cloth episodes (`qdp_evaluate --sets train`, every move made): the one with
the highest mean final coverage (qdp_policy.core.stop.choose_threshold); other sets are refused.

`--pool A1 A2 ... vs B1 B2 ...` pools runs (training seeds) of two methods: per cloth that every run evaluated,
the mean improvement over A's runs minus the mean over B's, then the mean and standard error of that over the
cloths, per cloth set and over all (join a run's normal and large evaluations with `+`). With one run of each it
is the plain paired difference; with equal numbers it is the mean of the seed-by-seed paired differences. The
standard error is over cloths for these runs: it does not hold the spread between training seeds, which two or
three runs cannot measure.

    qdp_compare --pool qdp_s0_normal+qdp_s0_large qdp_s1_normal+qdp_s1_large vs mvp_s0_n+mvp_s0_l mvp_s1_n+mvp_s1_l
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_common.workspace import Workspace
from qdp_policy.core.stop import StopRule, truncate


class MissingActions(ValueError):
    """An evaluation written before episodes.csv recorded the actions."""


@dataclass(frozen=True)
class Episode:
    method: str
    cloth_set: str
    index: int
    coverages: np.ndarray
    actions: np.ndarray | None
    """(n, 4) pick x, pick y, place x, place y [m]; None for files written before the column existed."""
    q_values: np.ndarray | None = None
    """(n,) Q3 of each move made (NaN for a method without one); None for files from before the column."""
    thetas: np.ndarray | None = None
    """(n,) the primitive parameter of each move made (its unit is the learnt parameter's)."""
    stop: str = "max_interactions"
    """Why the episode ended (qdp_policy.core.stop.STOP_REASONS; files without the column: the budget)."""

    @property
    def improvement(self) -> float:
        return float(self.coverages.max() - self.coverages[0])


def load_episodes(spec: str) -> tuple[str, list[Episode]]:
    """`PATH[+PATH...][@PREFIX]` -> (label, episodes of the one method it selects; a run split with --first-index
    is joined with +). Errors name what was wrong."""
    paths_text, _, prefix = spec.partition("@")
    episodes: list[Episode] = []
    for path_text in paths_text.split("+"):
        episodes += _read(Path(path_text), prefix)
    methods = sorted({e.method for e in episodes})
    if not methods:
        raise ValueError(f"{paths_text} has no method starting with {prefix!r}")
    if len(methods) > 1:
        raise ValueError(f"{paths_text} holds {methods}: add @PREFIX to choose one")
    keys = [(e.cloth_set, e.index) for e in episodes]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{paths_text} evaluates a cloth twice: join only the parts of one split run")
    first = Path(paths_text.split("+")[0])
    return f"{methods[0]} ({first.parent.name if first.name == 'episodes.csv' else first.name})", episodes


def read_episodes(path: Path, prefix: str = "") -> list[Episode]:
    """Every episode of `path` (an episodes.csv or its folder) whose method starts with `prefix`."""
    return _read(Path(path), prefix)


def _read(path: Path, prefix: str) -> list[Episode]:
    if path.is_dir():
        path = path / "episodes.csv"
    if not path.is_file():
        raise ValueError(f"{path} does not exist: give an evaluation's episodes.csv or its --out directory")
    episodes = []
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {"method", "set", "index", "coverages"} - set(reader.fieldnames or [])
        if missing:
            raise ValueError(f"{path} lacks the columns {sorted(missing)}: not a qdp_evaluate episodes.csv")
        for line, row in enumerate(reader, start=2):
            if not row["method"].startswith(prefix):
                continue
            try:
                coverages = np.array([float(x) for x in row["coverages"].split()])
                actions = None
                if row.get("actions"):
                    actions = np.array([[float(v) for v in a.split(",")] for a in row["actions"].split()])
                    if actions.shape[1] != 4:
                        raise ValueError(f"an action has {actions.shape[1]} values, not 4")
                q_values = np.array([float(x) for x in row["q_values"].split()]) if row.get("q_values") else None
                thetas = np.array([float(x) for x in row["thetas"].split()]) if row.get("thetas") else None
            except ValueError as exc:
                raise ValueError(f"{path} line {line}: {exc}") from None
            if coverages.size == 0 or not np.isfinite(coverages).all():
                raise ValueError(f"{path} line {line}: the coverages must be one or more finite numbers")
            episodes.append(Episode(row["method"], row["set"], int(row["index"]), coverages, actions, q_values,
                                    thetas, row.get("stop") or "max_interactions"))
    return episodes


def standard_error(diff: np.ndarray) -> float:
    """Standard error of the mean of paired differences (NaN for fewer than two)."""
    return float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan")


def paired(base: list[Episode], other: list[Episode]) -> dict:
    """base - other in improvement over the cloths both evaluated."""
    b = {(e.cloth_set, e.index): e.improvement for e in base}
    o = {(e.cloth_set, e.index): e.improvement for e in other}
    keys = sorted(set(b) & set(o))
    if not keys:
        raise ValueError("the two evaluations share no cloth (set and index): nothing to pair")
    diff = np.array([b[k] - o[k] for k in keys])
    se = standard_error(diff)
    return {"cloths": len(keys), "other_mean": float(np.mean([o[k] for k in keys])),
            "other_std": float(np.std([o[k] for k in keys])), "diff_mean": float(diff.mean()), "diff_se": se,
            "base_better": int((diff > 0).sum())}


def pooled(group_a: list[list[Episode]], group_b: list[list[Episode]]) -> list[dict]:
    """Per cloth that every run of both groups evaluated: mean improvement over A's runs - mean over B's; one row
    per cloth set (sorted) and, when there are several, one for all of them."""
    if not group_a or not group_b:
        raise ValueError("--pool needs at least one run on each side of 'vs': A1 [A2 ...] vs B1 [B2 ...]")
    runs = [{(e.cloth_set, e.index): e.improvement for e in eps} for eps in group_a + group_b]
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


def pool_report(specs_a: list[str], specs_b: list[str]) -> str:
    """The Markdown table `qdp_compare --pool` prints (`pooled` checks that both sides have a run)."""
    loaded_a, loaded_b = [load_episodes(s) for s in specs_a], [load_episodes(s) for s in specs_b]
    rows = pooled([e for _, e in loaded_a], [e for _, e in loaded_b])
    names_a, names_b = ("; ".join(label for label, _ in loaded) for loaded in (loaded_a, loaded_b))
    lines = [f"Pooled: A = the mean of {len(loaded_a)} run(s) ({names_a}), B = the mean of {len(loaded_b)} "
             f"run(s) ({names_b}), per cloth every run evaluated (the standard error is over cloths, not "
             "seeds)", "", "| cloth set | cloths | A's improvement | B's improvement | A - B per cloth | A better on | "
             "median A - B |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        se = "-" if np.isnan(r["diff_se"]) else f"{r['diff_se'] * 100:.1f}"
        lines.append(f"| {r['set']} | {r['cloths']} | {r['a_mean']:+.3f} | {r['b_mean']:+.3f} | "
                     f"{r['diff_mean'] * 100:+.1f} ± {se} pp | {r['a_better']} of {r['cloths']} | "
                     f"{r['diff_median'] * 100:+.1f} pp |")
    return "\n".join(lines) + "\n"


def moves(episodes: list[Episode], short_m: float = 0.10, workspace: Workspace | None = None,
          edge_m: float = 0.02) -> dict:
    """What the interactions did: short places, median distance, gains, distinct place points, places within
    `edge_m` of `workspace`'s edge (default: the default Workspace) and the busiest place point (1 cm grid)."""
    workspace = workspace if workspace is not None else Workspace()
    dist, gain, place_xy = [], [], []
    for e in episodes:
        if e.actions is None:
            raise MissingActions(f"{e.method} cloth {e.index} has no recorded actions (an evaluation from before "
                                 f"episodes.csv had the column): re-run it for --moves")
        n = min(len(e.actions), len(e.coverages) - 1)
        a = e.actions[:n]
        dist.extend(np.linalg.norm(a[:, 2:] - a[:, :2], axis=1))
        gain.extend(np.diff(e.coverages)[:n])
        place_xy.extend(a[:, 2:])
    dist, gain = np.array(dist), np.array(gain)
    if dist.size == 0:
        raise ValueError("no interactions to describe")
    short = dist < short_m
    place_xy = np.array(place_xy)
    edge = workspace.edge_distance_xy(place_xy[:, 0], place_xy[:, 1]) < edge_m
    points, counts = np.unique(np.round(place_xy, 2), axis=0, return_counts=True)
    busiest = int(np.argmax(counts))  # np.unique sorts the points: ties go to the smallest x, then y

    def mean_pp(sel: np.ndarray) -> float:
        return float(gain[sel].mean() * 100) if sel.any() else float("nan")

    return {"interactions": int(dist.size), "short": int(short.sum()), "median_m": float(np.median(dist)),
            "short_gain_pp": mean_pp(short), "long_gain_pp": mean_pp(~short), "distinct_places": len(points),
            "edge": int(edge.sum()), "edge_gain_pp": mean_pp(edge),
            "busiest_place_m": (float(points[busiest, 0]), float(points[busiest, 1])),
            "busiest_count": int(counts[busiest])}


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


def choose_stop_report(spec: str, target_coverage: float | None = None) -> str:
    """`--choose-stop-q`: the candidates' table and the chosen threshold of the episodes `spec` selects."""
    from qdp_policy.core.stop import choose_threshold

    label, episodes = load_episodes(spec)
    foreign = sorted({e.cloth_set for e in episodes} - {"train"})
    if foreign:
        raise ValueError(f"{spec}: the stop threshold is chosen on training cloths only (qdp_evaluate --sets train); "
                         f"these episodes include the evaluation sets {foreign}")
    early = [e.index for e in episodes if e.stop != "max_interactions"]
    if early:
        raise ValueError(f"{spec}: cloths {early} ended before their budget: choose on episodes made with every move")
    if any(e.q_values is None for e in episodes):
        raise ValueError(f"{spec} has no q_values column: re-run it with qdp_evaluate")
    max_moves = max(len(e.coverages) - 1 for e in episodes)
    choice = choose_threshold([(e.coverages, e.q_values) for e in episodes], max_moves, target_coverage)
    lines = [f"# Stop threshold for {label}: {len(episodes)} training cloths, {max_moves} interactions"
             + (f", target coverage {target_coverage:g}" if target_coverage is not None else ""), "",
             "| Q3 threshold | final coverage | max coverage | moves made |", "|---|---|---|---|"]
    lines += [f"| {t:g} | {f:.4f} | {m:.4f} | {n:.2f} |" for t, f, m, n in choice.table]
    lines += ["", f"RESULT stop_q_threshold={choice.threshold:g} final={choice.final_mean:.4f} "
                  f"max={choice.max_mean:.4f} moves={choice.moves_mean:.2f}"]
    return "\n".join(lines) + "\n"


def load_moves(spec: str) -> list[dict]:
    """The rows of the moves.csv beside each part of `PATH[+PATH...][@PREFIX]` whose method starts with PREFIX;
    ValueError naming the file when one is missing (an evaluation written without it)."""
    paths_text, _, prefix = spec.partition("@")
    rows: list[dict] = []
    for path_text in paths_text.split("+"):
        path = Path(path_text)
        path = (path if path.is_dir() else path.parent) / "moves.csv"
        if not path.is_file():
            raise ValueError(f"{path} does not exist: an evaluation without moves.csv; re-run it "
                             f"for --executor")
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if not {"method", "grasp_distance_m", "failure"} <= set(reader.fieldnames or []):
                raise ValueError(f"{path} is not a qdp_evaluate moves.csv")
            rows += [r for r in reader if r["method"].startswith(prefix)]
    return rows


def executor_summary(rows: list[dict]) -> dict:
    """Grasps, grasp distance (median, p90), TCP error at the grasp, release error, tracking RMS (median) and max,
    aborted primitives, failed moves home and rejected goals over moves.csv rows."""
    if not rows:
        raise ValueError("no moves to describe")

    def values(key: str) -> np.ndarray:
        v = np.array([float(r[key]) for r in rows])
        return v[np.isfinite(v)]

    def stat(key: str, fn, q: float | None = None) -> float:
        v = values(key)
        return float("nan") if v.size == 0 else float(fn(v) if q is None else fn(v, q))

    return {"moves": len(rows), "grasps": sum(int(r["grasp"]) for r in rows),
            "grasp_median_m": stat("grasp_distance_m", np.median),
            "grasp_p90_m": stat("grasp_distance_m", np.percentile, 90),
            "tcp_error_median_m": stat("grasp_tcp_error_m", np.median),
            "release_median_m": stat("release_error_m", np.median),
            "tracking_rms_median_m": stat("tracking_rms_m", np.median),
            "tracking_max_m": stat("tracking_max_m", np.max),
            "aborted": sum(bool(r["failure"]) for r in rows), "home_failed": sum(bool(r["home_failure"]) for r in rows),
            "rejected": sum(bool(r["rejected"]) for r in rows)}


def first_moves(base: list[Episode], other: list[Episode], tolerance_m: float = 1e-3) -> dict:
    """Over the cloths where `other`'s first move is `base`'s (pick and place within `tolerance_m`; the parameter
    is not in episodes' actions, so the same policy is assumed), base - other in that move's coverage gain."""
    b = {(e.cloth_set, e.index): e for e in base}
    cloths, diffs = 0, []
    for e in other:
        be = b.get((e.cloth_set, e.index))
        if be is None:
            continue
        cloths += 1
        if (be.actions is not None and e.actions is not None and len(be.actions) and len(e.actions)
                and np.abs(be.actions[0] - e.actions[0]).max() <= tolerance_m):
            diffs.append((be.coverages[1] - be.coverages[0]) - (e.coverages[1] - e.coverages[0]))
    d = np.array(diffs)
    return {"cloths": cloths, "same": len(diffs), "diff_mean": float(d.mean()) if d.size else float("nan"),
            "diff_se": standard_error(d) if d.size else float("nan"), "base_better": int((d > 0).sum())}


def _cm(value: float) -> str:
    return "-" if np.isnan(value) else f"{value * 100:.1f} cm"


def _pp(value: float) -> str:
    return "-" if np.isnan(value) else f"{value:+.2f} pp"


def report(specs: list[str], with_moves: bool = False, short_m: float = 0.10, workspace: Workspace | None = None,
           edge_m: float = 0.02, stop_q: list[float] | None = None, with_executor: bool = False) -> str:
    """The Markdown tables `qdp_compare` prints."""
    if not specs or (len(specs) < 2 and not with_moves and not stop_q and not with_executor):
        raise ValueError("give a base and at least one evaluation to compare with it (or one with --moves, "
                         "--executor or --stop-q)")
    loaded = [load_episodes(s) for s in specs]
    base_label, base = loaded[0]
    sections = []
    if len(loaded) > 1:
        rows = [f"Paired against the base, {base_label}: improvement {np.mean([e.improvement for e in base]):+.3f}",
                "", "| evaluation | cloths | its improvement | base - it, paired | base better on |",
                "|---|---|---|---|---|"]
        for label, eps in loaded[1:]:
            p = paired(base, eps)
            rows.append(f"| {label} | {p['cloths']} | {p['other_mean']:+.3f} ± {p['other_std']:.3f} | "
                        f"{p['diff_mean'] * 100:+.1f} ± {p['diff_se'] * 100:.1f} pp | "
                        f"{p['base_better']} of {p['cloths']} |")
        sections.append("\n".join(rows))
    if with_moves:
        rows = [f"| evaluation | places under {short_m * 100:g} cm from the pick | median pick-to-place | "
                f"mean gain of those | mean gain of the longer ones | distinct place points (1 cm) | "
                f"places within {edge_m * 100:g} cm of the workspace edge (their mean gain) | place point used most |",
                "|---|---|---|---|---|---|---|---|"]
        for label, eps in loaded:
            try:
                m = moves(eps, short_m, workspace, edge_m)
            except MissingActions:
                rows.append(f"| {label} | not recorded (an evaluation from before the actions column) | | | | | | |")
                continue
            rows.append(f"| {label} | {m['short']} of {m['interactions']} | {m['median_m'] * 100:.1f} cm | "
                        f"{_pp(m['short_gain_pp'])} | {_pp(m['long_gain_pp'])} "
                        f"({m['interactions'] - m['short']}) | {m['distinct_places']} | "
                        f"{m['edge']} of {m['interactions']} ({_pp(m['edge_gain_pp'])}) | "
                        f"({m['busiest_place_m'][0]:.2f}, {m['busiest_place_m'][1]:.2f}) m, {m['busiest_count']} |")
        sections.append("\n".join(rows))
    if with_executor:
        rows = ["What the executor saw", "", "| evaluation | grasps | grasp distance, median / p90 | TCP error at the "
                "grasp, median | release error, median | tracking RMS, median / max | aborted | failed home | "
                "rejected |", "|---|---|---|---|---|---|---|---|---|"]
        for spec, (label, _eps) in zip(specs, loaded):
            x = executor_summary(load_moves(spec))
            rows.append(f"| {label} | {x['grasps']} of {x['moves']} | {_cm(x['grasp_median_m'])} / "
                        f"{_cm(x['grasp_p90_m'])} | {_cm(x['tcp_error_median_m'])} | {_cm(x['release_median_m'])} | "
                        f"{_cm(x['tracking_rms_median_m'])} / {_cm(x['tracking_max_m'])} | {x['aborted']} | "
                        f"{x['home_failed']} | {x['rejected']} |")
        if len(loaded) > 1:
            rows += ["", "First moves, where they are the base's: the gain of that move, base - it", "",
                     "| evaluation | same first move | base - it, paired | base better on |", "|---|---|---|---|"]
            for label, eps in loaded[1:]:
                f = first_moves(base, eps)
                gap = "-" if np.isnan(f["diff_mean"]) else f"{f['diff_mean'] * 100:+.1f} ± {f['diff_se'] * 100:.1f} pp"
                rows.append(f"| {label} | {f['same']} of {f['cloths']} | {gap} | {f['base_better']} of {f['same']} |")
        sections.append("\n".join(rows))
    if stop_q:
        rows = [f"Stopping {base_label} before its first move whose Q3 is below the threshold (the same episodes, cut)",
                "", "| Q3 threshold | episodes stopped early | moves made, mean | max coverage | final coverage | "
                "final - all moves, paired | better / worse on |", "|---|---|---|---|---|---|---|"]
        for t in stop_q:
            r = stop_rule(base, t)
            rows.append(f"| {t:g} | {r['stopped']} of {r['episodes']} | {r['moves_mean']:.1f} | {r['max_mean']:.3f} | "
                        f"{r['final_mean']:.3f} (all moves {r['full_final_mean']:.3f}) | "
                        f"{r['final_diff_mean'] * 100:+.1f} ± {r['final_diff_se'] * 100:.1f} pp | "
                        f"{r['better']} / {r['worse']} |")
        sections.append("\n".join(rows))
    return "\n\n".join(sections) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evaluations", nargs="+", help="episodes.csv or its directory, optionally @METHOD_PREFIX; "
                                                       "the first is the base")
    parser.add_argument("--moves", action="store_true", help="also describe each policy's moves")
    parser.add_argument("--short-m", type=float, default=0.10, help="a place closer than this to the pick is short")
    parser.add_argument("--edge-m", type=float, default=0.02,
                        help="a place closer than this to the workspace's edge is an edge place")
    parser.add_argument("--stop-q", type=lambda t: [float(x) for x in t.split(",")], default=None,
                        metavar="T1,T2,...", help="also cut the base's episodes before the first move whose Q3 is "
                                                  "below each threshold (its episodes.csv must have q_values)")
    parser.add_argument("--choose-stop-q", action="store_true",
                        help="choose the stop rule's Q3 threshold on the base's episodes, which must be training "
                             "cloths (qdp_evaluate --sets train) made with every move: the threshold with the highest "
                             "mean final coverage (qdp_policy.core.stop.choose_threshold)")
    parser.add_argument("--target-coverage", type=float, default=None,
                        help="with --choose-stop-q: the target coverage the rule also stops at (policy_node's)")
    parser.add_argument("--executor", action="store_true",
                        help="also describe what the executor saw (moves.csv: grasp distance, tracking, aborts) and "
                             "pair the first moves that are the base's")
    parser.add_argument("--pool", action="store_true",
                        help="pool runs: the evaluations are A1 [A2 ...] vs B1 [B2 ...]; per cloth the mean over A's "
                             "runs - the mean over B's")
    parser.add_argument("--sim-config", type=Path, default=None,
                        help="sim YAML whose workspace the edge is measured on (default config/sim.yaml)")
    args = parser.parse_args(argv)
    if not 0 < args.short_m < 2:
        print(f"qdp_compare: --short-m {args.short_m} must be in (0, 2) m", file=sys.stderr)
        return 2
    if not 0 < args.edge_m < 0.5:
        print(f"qdp_compare: --edge-m {args.edge_m} must be in (0, 0.5) m", file=sys.stderr)
        return 2
    if args.choose_stop_q:
        try:
            print(choose_stop_report(args.evaluations[0], args.target_coverage), end="")
        except ValueError as exc:
            print(f"qdp_compare: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.pool:
        if args.moves or args.stop_q or args.executor:
            print("qdp_compare: --pool does not combine with --moves, --stop-q or --executor", file=sys.stderr)
            return 2
        if args.evaluations.count("vs") != 1:
            print("qdp_compare: --pool needs the runs as A1 [A2 ...] vs B1 [B2 ...] (one 'vs')", file=sys.stderr)
            return 2
        cut = args.evaluations.index("vs")
        try:
            print(pool_report(args.evaluations[:cut], args.evaluations[cut + 1:]), end="")
        except ValueError as exc:
            print(f"qdp_compare: {exc}", file=sys.stderr)
            return 2
        return 0
    try:
        from qdp_franka_sim.core.load import load_sim_config  # deferred: only the moves report needs the sim's config

        workspace = load_sim_config(args.sim_config).workspace if args.moves else None
        print(report(args.evaluations, args.moves, args.short_m, workspace, args.edge_m, args.stop_q, args.executor),
              end="")
    except ValueError as exc:
        print(f"qdp_compare: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
