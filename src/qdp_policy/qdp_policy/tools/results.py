"""docs/results.md from the evaluations committed under results/: every table and plot of the results page.

    qdp_report results [--results DIR] [--out PAGE] [--readme FILE] [--check]

`results/rows.yaml` names each evaluation (the `qdp_evaluate` command that wrote its folder, the checkpoints it
ran) and each claim (two methods, of one evaluation or of `evaluation` and `evaluation_b`, paired per cloth, and
the claim's target). This program reads
the per-episode `episodes.csv` of each folder and writes the page and its plots (`docs/img/results_*.png`); it
holds no number of its own. `--check` writes nothing and exits 1 when the page or a plot differs from what the
CSVs give (tests/test_results_report.py runs it).

Statistics: improvement = max coverage within the episode (start included) - start coverage, over the cloth's
flat area; mean ± standard error over cloths; a claim's difference is paired per cloth (both methods start from
the same crumpled cloth), mean ± standard error of the per-cloth differences. Verdicts against a target T [pp]:
"cleared" when the difference minus two standard errors is at least T; "mean above target, not cleared at 2 SE"
when only the mean is; "above zero at 2 SE, below target" when the difference minus two standard errors is above
zero but the mean is below T; "level" when the difference is within two standard errors of zero; "below zero at
2 SE" otherwise; "identical on every cloth" when the two methods made the same episodes. A claim compares the
improvement unless its `metric` says `final` (the coverage the episode ends with) or `max`.

`deployment` in rows.yaml lists the evaluations of the deployed system (the arm on the graph's physics): per
episode the start, max and final coverage, the moves made, the moves until the max and the moves that lost
coverage, and why it ended; summarised against the target on max - final (`gap_verdict`), with a plot.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from qdp_common import cli
from qdp_common.paths import repo_root
from qdp_policy.core.episodes import Episode, read_episodes
from qdp_policy.core.eval_methods import VALUED
from qdp_policy.core.evaluation import INTERACTIONS
from qdp_policy.core.stats import (
    METRICS,
    MethodStats,
    format_pm,
    method_stats,
    paired_pp,
    standard_error,
    theta_counts,
    verdict,
)
from qdp_policy.core.stop import StopRule, rule_label, truncate
from qdp_policy.tools.headroom_report import render_headroom
from qdp_policy.tools.report_deployment import deployment_rows, render_deployment
from qdp_policy.tools.report_plots import plot_coverage, plot_thetas


def select(episodes: list[Episode], method: str) -> list[Episode]:
    chosen = [e for e in episodes if e.method == method]
    if not chosen:
        raise ValueError(f"no episodes of method {method!r}; the evaluation has {sorted({e.method for e in episodes})}")
    return chosen


def derive_stopped(episodes: list[Episode], stop: dict) -> list[Episode]:
    """`episodes` (every move made) as the stop rule `stop` (StopRule's fields) ends them: the moves before a stop
    are the same moves, so this is what `qdp_evaluate --stop-q --target-coverage` gives (tests/test_policy_stop.py
    runs it live); the method is named as that run names it."""
    rule = StopRule(int(stop.get("max_interactions", INTERACTIONS)), stop.get("target_coverage"),
                    stop.get("q_threshold"))
    out = []
    for e in episodes:
        if e.q_values is None:
            raise ValueError(f"{e.method} cloth {e.index} has no q_values: the stop rule cannot be applied to it")
        cut = truncate(e.coverages, e.q_values, rule, e.stop)
        label = rule_label(e.method, rule, e.method.startswith(tuple(f"{kind}(" for kind in VALUED)))
        k = cut.moves
        out.append(Episode(label, e.cloth_set, e.index, cut.coverages, None if e.actions is None else e.actions[:k],
                           e.q_values[:k], None if e.thetas is None else e.thetas[:k], cut.reason))
    return out


def load_all(folder: Path, spec: dict) -> dict[str, list[Episode]]:
    out = {}
    for name, ev in spec["evaluations"].items():
        if "derived_from" in ev:  # after the evaluations they derive from (rows.yaml lists those first)
            if ev["derived_from"] not in out:
                raise ValueError(f"{name} derives from {ev['derived_from']!r}, which rows.yaml does not list before it")
            out[name] = derive_stopped(out[ev["derived_from"]], ev["stop"])
            continue
        path = folder / name
        if not (path / "episodes.csv").is_file():
            raise ValueError(f"{path}/episodes.csv does not exist: re-run the evaluation that results/rows.yaml "
                             f"names for {name!r}, or remove its rows")
        out[name] = read_episodes(path / "episodes.csv")
    return out


@dataclass(frozen=True)
class Claim:
    claim: str
    budget: str
    sets: str
    a: MethodStats
    b: MethodStats
    cloths: int
    diff_pp: float
    se_pp: float
    better: int
    target_pp: float
    verdict: str
    metric: str = "improvement"
    a_value: str = ""
    """A's mean ± standard error of the metric (coverage units)."""
    b_value: str = ""


def _metric_pm(episodes: list[Episode], metric: str) -> str:
    values = np.array([METRICS[metric](e) for e in episodes])
    return format_pm(float(values.mean()), standard_error(values), "+.3f" if metric == "improvement" else ".3f")


def claims(spec: dict, data: dict[str, list[Episode]]) -> list[Claim]:
    """Each claim of rows.yaml: its two methods' statistics and their paired difference against the target."""
    out = []
    for row in spec["claims"]:
        names = (row["evaluation"], row.get("evaluation_b", row["evaluation"]))  # B may come from another one
        for name in names:
            if name not in data:
                raise ValueError(f"claim {row['claim']!r} names the evaluation {name!r}, which rows.yaml does not "
                                 f"list ({sorted(data)})")
        a, b = select(data[names[0]], row["a"]), select(data[names[1]], row["b"])
        sets = list(row.get("sets", sorted({e.cloth_set for e in a}, key=list(spec["set_order"]).index)))
        a = [e for e in a if e.cloth_set in sets]
        b = [e for e in b if e.cloth_set in sets]
        metric = row.get("metric", "improvement")
        mean, se, better, n = paired_pp(a, b, metric)
        label = ", ".join(sets)
        la, lb = row["a"], row["b"]
        if names[0] != names[1]:  # the same method may be in both: name its evaluation
            la, lb = f"{la} [{names[0]}]", f"{lb} [{names[1]}]"
        out.append(Claim(row["claim"], row["budget"], label, method_stats(la, label, a),
                         method_stats(lb, label, b), n, mean, se, better, float(row["target_pp"]),
                         verdict(mean, se, float(row["target_pp"])), metric,
                         _metric_pm(a, metric), _metric_pm(b, metric)))
    return out


README_BEGIN, README_END = "<!-- results:begin -->", "<!-- results:end -->"


def readme_block(spec: dict, data: dict[str, list[Episode]]) -> str:
    """The README's results table: one line a claim."""
    lines = [README_BEGIN, "| claim | training budget | cloths | compared | A - B [pp] | target [pp] | verdict |",
             "|---|---|---|---|---|---|---|"]
    for c in claims(spec, data):
        lines.append(f"| {c.claim} (A = `{c.a.method}`, B = `{c.b.method}`) | {c.budget} | {c.cloths} {c.sets} | "
                     f"{c.metric} | {c.diff_pp:+.1f} ± {c.se_pp:.1f} | {c.target_pp:+g} | {c.verdict} |")
    if spec.get("deployment"):
        lines += ["", "| deployed (the arm, the graph's physics) | cloths | start | max | final | max - final [pp] "
                  "| moves | target [pp] | verdict |", "|---|---|---|---|---|---|---|---|---|"]
        for d in deployment_rows(spec, data):
            lines.append(f"| {d.label} | {d.cloths} | {d.start} | {d.max} | {d.final} | {d.gap} | {d.moves} | "
                         f"<= {d.target_pp:g} | {d.verdict} |")
    return "\n".join([*lines, README_END])


def with_readme_block(readme: str, block: str) -> str:
    if README_BEGIN not in readme or README_END not in readme:
        raise ValueError(f"the README has no {README_BEGIN} ... {README_END} block to write the results table into")
    head, rest = readme.split(README_BEGIN, 1)
    return head + block + rest.split(README_END, 1)[1]


def measured_sections(folder: Path, spec: dict) -> list[str]:
    """The page's sections for rows.yaml's `measurements`: each a bench's committed CSV (under `folder`) rendered
    with its title, what it is and the command that wrote it. The one kind is `headroom`
    (bench/adaptation_headroom.py, qdp_policy.tools.headroom_report)."""
    lines: list[str] = []
    for name, m in (spec.get("measurements") or {}).items():
        if m.get("kind") != "headroom":
            raise ValueError(f"measurement {name!r} has kind {m.get('kind')!r}; the one kind is 'headroom'")
        lines += [f"## {m['title']}", "", m["about"].strip(), "", "```", m["command"].strip(), "```", "",
                  render_headroom(folder / m["csv"]).strip(), ""]
    return lines


def render(spec: dict, data: dict[str, list[Episode]], img_ref: str,
           sections: list[str] | None = None) -> tuple[str, dict[str, Callable[[Path], None]]]:
    """The page's Markdown and its plots, as {file name: function writing it to a path}; `sections` (Markdown
    lines, `measured_sections`) go after the claims and the deployment."""
    plots: dict[str, Callable[[Path], None]] = {}
    lines = [
        "# Results",
        "",
        "<!-- Written by `qdp_report results` from results/ (rows.yaml and each evaluation's episodes.csv); do not",
        "edit by hand: tests/test_results_report.py fails when this page differs from what the CSVs give. -->",
        "",
        spec["intro"].strip(),
        "",
        "## Claims",
        "",
        "Each row pairs two methods of one evaluation cloth by cloth (difference = A - B in the compared quantity:",
        "the improvement, max - start, unless the row says the final or the max coverage; mean ± standard error",
        "over the cloths; A better on k of n). Verdicts against the target, at two standard errors, as the module",
        "docstring of `qdp_policy.tools.results` defines them.",
        "",
        "| claim | budget | A | B | cloths | compared | A | B | A - B [pp] | A better | target | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in claims(spec, data):
        lines.append(f"| {c.claim} | {c.budget} | {c.a.method} | {c.b.method} | {c.cloths} ({c.sets}) | {c.metric} | "
                     f"{c.a_value} | {c.b_value} | **{c.diff_pp:+.1f} ± {c.se_pp:.1f}** | "
                     f"{c.better} of {c.cloths} | {c.target_pp:+g} | {c.verdict} |")
    if spec.get("deployment"):
        deployment_lines, deployment_plots = render_deployment(spec, data, img_ref)
        lines += deployment_lines
        plots.update(deployment_plots)
    if sections:
        lines += ["", *sections]
    lines += ["", "## Evaluations", ""]
    for name, ev in spec["evaluations"].items():
        episodes = data[name]
        lines += [f"### {ev['title']}", "", ev["about"].strip(), "", "```", ev["command"].strip(), "```", ""]
        lines += ["| set | method | cloths | start | max coverage | improvement | final | moves to max |",
                  "|---|---|---|---|---|---|---|---|"]
        groups = []
        for cloth_set in sorted({e.cloth_set for e in episodes}, key=list(spec["set_order"]).index):
            for method in sorted({e.method for e in episodes if e.cloth_set == cloth_set}):
                eps = [e for e in episodes if e.method == method and e.cloth_set == cloth_set]
                s = method_stats(method, cloth_set, eps)
                lines.append(f"| {cloth_set} | {method} | {s.cloths} | {s.start:.3f} | "
                             f"{format_pm(s.max_mean, s.max_se, '.3f')} | "
                             f"{format_pm(s.improvement_mean, s.improvement_se)} | "
                             f"{s.final_mean:.3f} | {s.moves_to_max:.1f} |")
                groups.append((f"{method} / {cloth_set}", eps))
        cov = f"results_{name}_coverage.png"
        plots[cov] = lambda path, g=groups, t=ev["title"]: plot_coverage(path, g, f"coverage per interaction: {t}")
        lines += ["", f"![coverage per interaction, mean and one standard error]({img_ref}/{cov})", ""]
        learnt = [(m, [e for e in episodes if e.method == m]) for m in sorted({e.method for e in episodes})
                  if m.startswith(("qdp(",))]
        if learnt:
            axis = {v: 0 for v in theta_counts(episodes)}  # every value any method used, learnt or not
            counts = [(m, {**axis, **theta_counts(eps)}) for m, eps in learnt]
            th = f"results_{name}_parameter.png"
            plots[th] = lambda path, c=counts, t=ev["parameter"]: plot_thetas(path, c, f"values chosen: {t}")
            lines += [f"Parameter values chosen ({ev['parameter']}), share of moves:", ""]
            lines += ["| method | " + " | ".join(f"{v:g}" for v in sorted({v for _, c in counts for v in c})) + " |",
                      "|---|" + "---|" * len({v for _, c in counts for v in c})]
            values = sorted({v for _, c in counts for v in c})
            for m, c in counts:
                total = sum(c.values())
                lines.append(f"| {m} | " + " | ".join(f"{c.get(v, 0) / total:.2f}" for v in values) + " |")
            lines += ["", f"![parameter values chosen]({img_ref}/{th})", ""]
    if spec.get("not_here"):
        lines += ["## Not measured here", "", spec["not_here"].strip(), ""]
    return "\n".join(lines).rstrip() + "\n", plots


PROG = "qdp_report"
USAGE = "qdp_report results [--results DIR] [--out PAGE] [--readme FILE] [--check]"


MALFORMED = (ValueError, KeyError, TypeError, AttributeError, OSError, yaml.YAMLError)
"""What reading rows.yaml and the files it names raises where they are not what qdp_report reads."""


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    """`qdp_report results ...` (the one report there is; the word keeps room for others)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (["-h"], ["--help"]):
        print(f"usage: {USAGE}  (the report of results/ as docs/results.md; qdp_report results --help)")
        return 0
    if argv[:1] != ["results"]:
        raise cli.UsageError("REPORT", argv[0] if argv else "", f"results ({USAGE})")
    argv = argv[1:]
    parser = cli.ArgumentParser(prog=PROG, usage=USAGE, description=__doc__.split("\n\n")[0])
    root = repo_root() or Path.cwd()
    parser.add_argument("--results", type=cli.existing_dir, default=str(root / "results"),
                        help="folder with rows.yaml")
    parser.add_argument("--out", type=cli.output_file, default=str(root / "docs" / "results.md"))
    parser.add_argument("--readme", type=cli.readable_file, default=str(root / "README.md"),
                        help="README whose results block gets the claims table")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if the page or a plot differs")
    args = parser.parse_args(argv)
    rows = cli.apply("--results", cli.yaml_file, str(args.results / "rows.yaml"))
    allowed = "a results folder whose rows.yaml names evaluations with their episodes.csv (qdp_report's form)"
    with cli.refused_as("--results", str(rows), allowed, MALFORMED):
        spec = yaml.safe_load(rows.read_text())
        data = load_all(args.results, spec)
        text, plots = render(spec, data, "img", measured_sections(args.results, spec))
        block = readme_block(spec, data)
    with cli.refused_as("--readme", str(args.readme), f"a README with a {README_BEGIN} ... {README_END} block"):
        readme = with_readme_block(args.readme.read_text(), block)
    img_dir = args.out.parent / "img"
    for argument, path, directory in (("--readme", args.readme, args.readme.parent), ("--out", args.out, img_dir)):
        problem = None if args.check else cli.writable_dir_problem(directory)
        if problem:  # the page's plots go to img/ beside it; the README is replaced by a file written beside it
            raise cli.UsageError(argument, str(path), f"a file whose {directory.name}/ can be written", problem)
    if cli.check_only():
        return cli.checked(PROG)
    if args.check:
        return check(args.out, img_dir, text, plots, args.readme, readme)
    with ExitStack() as outputs:  # every file complete before any replaces its old version
        outputs.enter_context(cli.staged(args.out)).write_text(text)
        outputs.enter_context(cli.staged(args.readme)).write_text(readme)
        for name, write in plots.items():
            write(outputs.enter_context(cli.staged(img_dir / name)))
    print(f"qdp_report results: wrote {args.out}, {len(plots)} plots in {img_dir} and the table in {args.readme}")
    return 0


def check(out: Path, img_dir: Path, text: str, plots: dict, readme_path: Path, readme: str) -> int:
    """1 and one line naming every file that differs from what results/ gives, else 0."""
    import tempfile

    stale = [] if out.is_file() and out.read_text() == text else [str(out)]
    if readme_path.read_text() != readme:
        stale.append(f"{readme_path} (its results block)")
    with tempfile.TemporaryDirectory() as tmp:
        for name, write in plots.items():
            fresh = Path(tmp) / name
            write(fresh)
            old = cv2.imread(str(img_dir / name)) if (img_dir / name).is_file() else None  # no OpenCV warning
            if old is None or not np.array_equal(old, cv2.imread(str(fresh))):
                stale.append(str(img_dir / name))
    if stale:
        shown = ", ".join(stale[:3]) + (f" and {len(stale) - 3} more" if len(stale) > 3 else "")
        cli.report(PROG, f"{shown} {'differs' if len(stale) == 1 else 'differ'} from what results/ "
                   "gives; run `qdp_report results`")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
