"""Compare evaluations cloth by cloth, and describe the moves a policy made (`qdp_compare`).

    qdp_compare outputs/eval_a outputs/eval_b@fixed --moves

Every input is an evaluation's `episodes.csv` (or the --out directory holding it; the parts of a run split
with --first-index joined with `+`), optionally followed by `@PREFIX` to keep only the methods whose name
starts with PREFIX (needed when the file holds several). The first input is the base. For each other input,
the cloths both evaluated (same set and index, hence the same seeded start) are paired: the table gives the
mean and standard error of base - other in coverage improvement (max - start) and on how many cloths the
base did better. Paired differences remove most of the
cloth-to-cloth spread, which is far larger than the gaps between methods on 10 cloths. Every input is read before
a table is printed: a missing, corrupt or empty episodes.csv, a prefix that selects no method, an option the
report does not use is one line naming it, exit code 2 (qdp_common.cli).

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

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from qdp_common import cli
from qdp_common.workspace import Workspace
from qdp_policy.core.episodes import Episode, read_episodes, read_moves
from qdp_policy.core.move_stats import MissingActions, executor_summary, first_moves, moves
from qdp_policy.core.stats import pair, pooled, standard_error, stop_rule
from qdp_policy.tools.evaluate import target_coverage_value


def load_episodes(spec: str) -> tuple[str, list[Episode]]:
    """`PATH[+PATH...][@PREFIX]` -> (label, episodes of the one method it selects; a run split with --first-index
    is joined with +). Errors name what was wrong."""
    paths_text, _, prefix = spec.partition("@")
    episodes: list[Episode] = []
    for path_text in paths_text.split("+"):
        episodes += read_episodes(Path(path_text), prefix)
    methods = sorted({e.method for e in episodes})
    if not methods:
        raise ValueError(f"{paths_text} has no method starting with {prefix!r}" if prefix else
                         f"{paths_text} holds no episodes")
    if len(methods) > 1:
        raise ValueError(f"{paths_text} holds {methods}: add @PREFIX to choose one")
    keys = [(e.cloth_set, e.index) for e in episodes]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{paths_text} evaluates a cloth twice: join only the parts of one split run")
    first = Path(paths_text.split("+")[0])
    return f"{methods[0]} ({first.parent.name if first.name == 'episodes.csv' else first.name})", episodes


def paired(base: list[Episode], other: list[Episode]) -> dict:
    """base - other in improvement over the cloths both evaluated (qdp_policy.core.stats.pair)."""
    p = pair(base, other)
    if not p.cloths:
        raise ValueError("the two evaluations share no cloth (set and index): nothing to pair")
    diff = p.diff
    return {"cloths": len(p.cloths), "other_mean": float(np.mean(p.b)), "other_se": standard_error(p.b),
            "diff_mean": float(diff.mean()), "diff_se": standard_error(diff), "base_better": int((diff > 0).sum())}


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
    return [row for path_text in paths_text.split("+") for row in read_moves(Path(path_text), prefix)]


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
                "", "| evaluation | cloths | its improvement ± SE | base - it, paired | base better on |",
                "|---|---|---|---|---|"]
        for label, eps in loaded[1:]:
            p = paired(base, eps)
            rows.append(f"| {label} | {p['cloths']} | {p['other_mean']:+.3f} ± {p['other_se']:.3f} | "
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


PROG = "qdp_compare"
EVALUATION_FORM = "an evaluation's episodes.csv or its --out directory (PATH[+PATH...][@PREFIX], one method)"


def _open_interval(low: float, high: float) -> Callable[[str], float]:
    """type= for a number strictly between `low` and `high` [m]."""
    def parse(text: str) -> float:
        value = cli.number()(text)
        if not low < value < high:
            raise cli.Refused(text, f"a number in ({low:g}, {high:g}) m")
        return value

    return parse


def _thresholds(text: str) -> list[float]:
    """type= of --stop-q: one or more finite numbers, comma separated."""
    try:
        return [cli.number()(t) for t in text.split(",")]
    except cli.Refused as exc:
        raise cli.Refused(text, "finite numbers separated by commas (T1,T2,...)", f"{exc.value!r} is not one") from exc


def _sim_config_file(text: str) -> Path:
    from qdp_franka_sim.core.load import load_sim_config  # deferred: pybullet, needed only for --moves' config

    return cli.loadable_file(load_sim_config, "a sim_node YAML (config/sim.yaml's form)")(text)


def _check_modes(args) -> None:
    """The options that go together (what one mode does not use is refused, not ignored)."""
    if args.choose_stop_q:
        extra = [flag for flag, on in (("--pool", args.pool), ("--moves", args.moves), ("--executor", args.executor),
                                       ("--stop-q", args.stop_q)) if on]
        if extra:
            raise cli.UsageError(extra[0], "with --choose-stop-q", "--choose-stop-q on its own (or with "
                                 "--target-coverage)")
        if len(args.evaluations) > 1:
            raise cli.UsageError("EVALUATION", " ".join(args.evaluations), "one evaluation with --choose-stop-q")
    elif args.target_coverage is not None:
        raise cli.UsageError("--target-coverage", f"{args.target_coverage:g}", "it with --choose-stop-q only (the "
                             "other reports do not use it)")
    if args.pool:
        extra = [flag for flag, on in (("--moves", args.moves), ("--stop-q", args.stop_q),
                                       ("--executor", args.executor)) if on]
        if extra:
            raise cli.UsageError(extra[0], "with --pool", "--pool without --moves, --stop-q or --executor")
        if args.evaluations.count("vs") != 1:
            raise cli.UsageError("--pool", " ".join(args.evaluations), "the runs as A1 [A2 ...] vs B1 [B2 ...] "
                                 "(one 'vs')")
    elif len(args.evaluations) < 2 and not (args.moves or args.stop_q or args.executor or args.choose_stop_q):
        raise cli.UsageError("EVALUATION", args.evaluations[0], "a base and at least one evaluation to compare "
                             "with it (or one with --moves, --executor or --stop-q)")


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("evaluations", nargs="+", metavar="EVALUATION",
                        help="episodes.csv or its directory, optionally @METHOD_PREFIX; the first is the base")
    parser.add_argument("--moves", action="store_true", help="also describe each policy's moves")
    parser.add_argument("--short-m", type=_open_interval(0.0, 2.0), default=0.10,
                        help="a place closer than this to the pick is short")
    parser.add_argument("--edge-m", type=_open_interval(0.0, 0.5), default=0.02,
                        help="a place closer than this to the workspace's edge is an edge place")
    parser.add_argument("--stop-q", type=_thresholds, default=None,
                        metavar="T1,T2,...", help="also cut the base's episodes before the first move whose Q3 is "
                                                  "below each threshold (its episodes.csv must have q_values)")
    parser.add_argument("--choose-stop-q", action="store_true",
                        help="choose the stop rule's Q3 threshold on the base's episodes, which must be training "
                             "cloths (qdp_evaluate --sets train) made with every move: the threshold with the highest "
                             "mean final coverage (qdp_policy.core.stop.choose_threshold)")
    parser.add_argument("--target-coverage", type=target_coverage_value, default=None,
                        help="with --choose-stop-q: the target coverage the rule also stops at (policy_node's)")
    parser.add_argument("--executor", action="store_true",
                        help="also describe what the executor saw (moves.csv: grasp distance, tracking, aborts) and "
                             "pair the first moves that are the base's")
    parser.add_argument("--pool", action="store_true",
                        help="pool runs: the evaluations are A1 [A2 ...] vs B1 [B2 ...]; per cloth the mean over A's "
                             "runs - the mean over B's")
    parser.add_argument("--sim-config", type=_sim_config_file, default=None,
                        help="sim YAML whose workspace the edge is measured on (default config/sim.yaml)")
    args = parser.parse_args(argv)
    _check_modes(args)
    specs = args.evaluations
    for spec in specs:
        if args.pool and spec == "vs":
            continue
        with cli.refused_as("EVALUATION", spec, EVALUATION_FORM):
            load_episodes(spec)
        if args.executor:
            with cli.refused_as("--executor", spec, "evaluations with the moves.csv qdp_evaluate writes"):
                load_moves(spec)
    if args.stop_q:
        base = load_episodes(specs[0])[1]
        with cli.refused_as("--stop-q", ",".join(f"{t:g}" for t in args.stop_q), "thresholds for a base whose "
                            "episodes.csv has the Q3 of each move (q_values)"):
            for t in args.stop_q:
                stop_rule(base, t)
    if args.choose_stop_q:
        with cli.refused_as("--choose-stop-q", specs[0], "training-cloth episodes (qdp_evaluate --sets train) made "
                            "with every move, with q_values"):
            text = choose_stop_report(specs[0], args.target_coverage)
    elif args.pool:
        cut = specs.index("vs")
        with cli.refused_as("--pool", " ".join(specs), "runs of A and of B that share cloths"):
            text = pool_report(specs[:cut], specs[cut + 1:])
    else:
        from qdp_franka_sim.core.load import load_sim_config  # deferred: only the moves report needs the sim's config

        workspace = load_sim_config(args.sim_config).workspace if args.moves else None
        with cli.refused_as("EVALUATION", " ".join(specs), "evaluations that share cloths with the base"):
            text = report(specs, args.moves, args.short_m, workspace, args.edge_m, args.stop_q, args.executor)
    if cli.check_only():
        return cli.checked(PROG)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
