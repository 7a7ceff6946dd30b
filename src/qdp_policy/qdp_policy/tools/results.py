"""docs/results.md from the evaluations committed under results/: every table and plot of the results page.

    qdp_report results [--results DIR] [--out PAGE] [--check]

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

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from qdp_common.paths import repo_root
from qdp_policy.tools.compare import Episode, read_episodes, standard_error

COLOURS_BGR = [(40, 160, 40), (200, 80, 30), (30, 30, 200), (150, 60, 150), (0, 150, 200), (90, 90, 90)]


@dataclass(frozen=True)
class MethodStats:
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


def method_stats(method: str, cloth_set: str, episodes: list[Episode]) -> MethodStats:
    starts = np.array([e.coverages[0] for e in episodes])
    maxes = np.array([e.coverages.max() for e in episodes])
    finals = np.array([e.coverages[-1] for e in episodes])
    to_max = np.array([int(np.argmax(e.coverages)) for e in episodes])
    return MethodStats(method, cloth_set, len(episodes), float(starts.mean()), float(maxes.mean()),
                       standard_error(maxes), float((maxes - starts).mean()), standard_error(maxes - starts),
                       float(finals.mean()), float(to_max.mean()))


METRICS: dict[str, Callable[[Episode], float]] = {
    "improvement": lambda e: e.improvement,
    "final": lambda e: float(e.coverages[-1]),
    "max": lambda e: float(e.coverages.max()),
}
"""What a claim compares per cloth: the improvement (max - start, the paper's), the final coverage (what a person
running the robot keeps), the max coverage."""


def paired_pp(a: list[Episode], b: list[Episode], metric: str = "improvement") -> tuple[float, float, int, int]:
    """(mean, standard error) of a - b in `metric` [pp] over the cloths both ran; a better on k of n."""
    if metric not in METRICS:
        raise ValueError(f"unknown claim metric {metric!r}; allowed: {sorted(METRICS)}")
    ia = {(e.cloth_set, e.index): METRICS[metric](e) for e in a}
    ib = {(e.cloth_set, e.index): METRICS[metric](e) for e in b}
    keys = sorted(set(ia) & set(ib))
    if len(keys) < 2:
        raise ValueError(f"a claim needs two or more cloths evaluated by both methods, found {len(keys)}")
    diff = np.array([ia[k] - ib[k] for k in keys]) * 100
    return float(diff.mean()), standard_error(diff), int((diff > 0).sum()), len(keys)


def verdict(mean: float, se: float, target: float) -> str:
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


def select(episodes: list[Episode], method: str) -> list[Episode]:
    chosen = [e for e in episodes if e.method == method]
    if not chosen:
        raise ValueError(f"no episodes of method {method!r}; the evaluation has {sorted({e.method for e in episodes})}")
    return chosen


def derive_stopped(episodes: list[Episode], stop: dict) -> list[Episode]:
    """`episodes` (every move made) as the stop rule `stop` (StopRule's fields) ends them: the moves before a stop
    are the same moves, so this is what `qdp_evaluate --stop-q --target-coverage` gives (tests/test_policy_stop.py
    runs it live); the method is named as that run names it."""
    from qdp_policy.core.stop import StopRule, rule_label, truncate

    rule = StopRule(int(stop.get("max_interactions", 10)), stop.get("target_coverage"), stop.get("q_threshold"))
    out = []
    for e in episodes:
        if e.q_values is None:
            raise ValueError(f"{e.method} cloth {e.index} has no q_values: the stop rule cannot be applied to it")
        cut = truncate(e.coverages, e.q_values, rule, e.stop)
        label = rule_label(e.method, rule, e.method.startswith(("qdp(", "fixed(")))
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


def _wrap(text: str, font: int, scale: float, width: int) -> list[str]:
    """`text` split at spaces into lines no wider than `width` pixels (a longer word keeps a line of its own)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and cv2.getTextSize(f"{lines[-1]} {word}", font, scale, 1)[0][0] <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines


def plot_coverage(path: Path, groups: list[tuple[str, list[Episode]]], title: str) -> None:
    """Mean coverage per interaction with a band of one standard error, one line per group, drawn with OpenCV."""
    h, margin, plot_w = 480, 60, 580
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.45
    labels = [f"{label} ({len(eps)})" for label, eps in groups]
    widest = max(cv2.getTextSize(text, font, scale, 1)[0][0] for text in labels)
    legend = min(max(widest + 24, 260), 560)
    w = margin + plot_w + legend
    legend_lines = [_wrap(text, font, scale, legend - 24) for text in labels]
    img = np.full((h, w, 3), 255, np.uint8)
    x_of = lambda i, n: int(margin + i / max(n - 1, 1) * (w - legend - margin))  # noqa: E731
    y_of = lambda c: int(h - margin - min(max(c, 0.0), 1.1) / 1.1 * (h - 1.5 * margin))  # noqa: E731
    n = max(len(e.coverages) for _, eps in groups for e in eps)
    cv2.rectangle(img, (margin, y_of(1.1)), (w - legend, h - margin), (0, 0, 0), 1)
    for tick in range(0, 11, 2):
        cv2.putText(img, f"{tick / 10:.1f}", (12, y_of(tick / 10) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.line(img, (margin, y_of(tick / 10)), (w - legend, y_of(tick / 10)), (225, 225, 225), 1)
    for i in range(n):
        cv2.putText(img, str(i), (x_of(i, n) - 5, h - margin + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, "interaction", (margin + plot_w // 2 - 40, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    for k, (_, eps) in enumerate(groups):
        curves = np.array([np.pad(e.coverages, (0, n - len(e.coverages)), mode="edge") for e in eps])
        mean = curves.mean(axis=0)
        se = curves.std(axis=0, ddof=1) / np.sqrt(len(curves)) if len(curves) > 1 else np.zeros(n)
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        band = np.array([[x_of(i, n), y_of(mean[i] + se[i])] for i in range(n)]
                        + [[x_of(i, n), y_of(mean[i] - se[i])] for i in reversed(range(n))], np.int32)
        overlay = img.copy()
        cv2.fillPoly(overlay, [band], tuple(int(0.35 * c + 0.65 * 255) for c in colour))
        img = cv2.addWeighted(overlay, 0.6, img, 0.4, 0)
        pts = np.array([[x_of(i, n), y_of(m)] for i, m in enumerate(mean)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        first_line = 50 + sum(18 * len(lines) + 6 for lines in legend_lines[:k])
        for j, line in enumerate(legend_lines[k]):
            cv2.putText(img, line, (w - legend + 12, first_line + 18 * j), font, scale, colour, 1)
    cv2.putText(img, title, (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


def theta_counts(episodes: list[Episode]) -> dict[float, int]:
    """How often each parameter value was chosen (the `thetas` column of episodes.csv)."""
    values, counts = np.unique(np.concatenate([e.thetas for e in episodes if e.thetas is not None]), return_counts=True)
    return {float(v): int(c) for v, c in zip(values, counts)}


def plot_thetas(path: Path, groups: list[tuple[str, dict[float, int]]], title: str) -> None:
    """Bars: the share of moves at each parameter value, one colour per group."""
    w, h, margin = 900, 360, 60
    img = np.full((h, w, 3), 255, np.uint8)
    values = sorted({v for _, c in groups for v in c})
    slot = (w - 2 * margin) / max(len(values), 1)
    bar = slot * 0.8 / max(len(groups), 1)
    y_of = lambda share: int(h - margin - share * (h - 2 * margin))  # noqa: E731
    cv2.line(img, (margin, h - margin), (w - margin, h - margin), (0, 0, 0), 1)
    for tick in (0.0, 0.5, 1.0):
        cv2.putText(img, f"{tick:.1f}", (12, y_of(tick) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for j, value in enumerate(values):
        cv2.putText(img, f"{value:g}", (int(margin + j * slot + slot * 0.35), h - margin + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for k, (label, counts) in enumerate(groups):
        total = sum(counts.values())
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        for j, value in enumerate(values):
            x0 = int(margin + j * slot + slot * 0.1 + k * bar)
            cv2.rectangle(img, (x0, y_of(counts.get(value, 0) / total)), (int(x0 + bar) - 2, h - margin), colour, -1)
        cv2.putText(img, f"{label} ({total} moves)", (w - 330, 40 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    cv2.putText(img, title, (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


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
    return _pm(float(values.mean()), standard_error(values), "+.3f" if metric == "improvement" else ".3f")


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


def _pm(mean: float, se: float, fmt: str = "+.3f") -> str:
    se_fmt = ".1f" if fmt.endswith(".1f") else ".3f"
    return f"{mean:{fmt}} ± {se:{se_fmt}}" if np.isfinite(se) else f"{mean:{fmt}}"


def render(spec: dict, data: dict[str, list[Episode]], img_ref: str) -> tuple[str, dict[str, Callable[[Path], None]]]:
    """The page's Markdown and its plots, as {file name: function writing it to a path}."""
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
                             f"{_pm(s.max_mean, s.max_se, '.3f')} | {_pm(s.improvement_mean, s.improvement_se)} | "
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


@dataclass(frozen=True)
class DeploymentRow:
    """One deployed evaluation's summary: mean ± standard error over its cloths."""

    label: str
    cloths: int
    start: str
    max: str
    final: str
    gap: str
    """max - final [pp]."""
    moves: str
    to_max: str
    lost: str
    ended: str
    target_pp: float
    verdict: str


LOST_PP = 1.0
"""A move lost coverage when the coverage after it is this much below the coverage before it [pp]."""


def _lost(e: Episode) -> int:
    return int((np.diff(e.coverages) * 100 < -LOST_PP).sum())


def gap_verdict(mean: float, se: float, target: float) -> str:
    """max - final against an upper bound T [pp]: "met at 2 SE" when mean + 2 SE <= T; "mean within target, not at
    2 SE" when only the mean is; "not met" otherwise."""
    if mean + 2 * se <= target:
        return "met at 2 SE"
    return "mean within target, not at 2 SE" if mean <= target else "not met"


def deployment_rows(spec: dict, data: dict[str, list[Episode]]) -> list[DeploymentRow]:
    """Each (evaluation, method) that rows.yaml's `deployment` lists: start, max, final, max - final, moves."""
    dep = spec["deployment"]
    out = []
    for name in dep["evaluations"]:
        if name not in data:
            raise ValueError(f"deployment names the evaluation {name!r}, which rows.yaml does not list "
                             f"({sorted(data)})")
        for method in sorted({e.method for e in data[name]}):
            eps = sorted((e for e in data[name] if e.method == method), key=lambda e: (e.cloth_set, e.index))

            def pm(values: list[float], fmt: str = ".3f") -> str:
                arr = np.array(values, float)
                return _pm(float(arr.mean()), standard_error(arr), fmt)

            gaps = np.array([(e.coverages.max() - e.coverages[-1]) * 100 for e in eps])
            reasons = {r: sum(e.stop == r for e in eps) for r in dict.fromkeys(e.stop for e in eps)}
            target = float(dep["final_gap_target_pp"])
            out.append(DeploymentRow(
                f"{method} [{name}]", len(eps), pm([e.coverages[0] for e in eps]),
                pm([e.coverages.max() for e in eps]), pm([e.coverages[-1] for e in eps]),
                f"{gaps.mean():.1f} ± {standard_error(gaps):.1f}", pm([len(e.coverages) - 1 for e in eps], ".1f"),
                pm([int(np.argmax(e.coverages)) for e in eps], ".1f"), pm([_lost(e) for e in eps], ".1f"),
                ", ".join(f"{r} {n}" for r, n in reasons.items()), target,
                gap_verdict(float(gaps.mean()), standard_error(gaps), target)))
    return out


def render_deployment(spec: dict, data: dict[str, list[Episode]], img_ref: str
                      ) -> tuple[list[str], dict[str, Callable[[Path], None]]]:
    """The page's deployment section: the summary against the target, each episode, the coverage per move."""
    dep = spec["deployment"]
    lines = ["", f"## {dep['title']}", "", dep["about"].strip(), "",
             f"Mean ± standard error over the cloths. A move lost coverage when the coverage after it is more than "
             f"{LOST_PP:g} pp below the coverage before it. Target: the final coverage within "
             f"{dep['final_gap_target_pp']:g} pp of the episode's maximum (`met at 2 SE` when the mean gap plus two "
             "standard errors is within it).", "",
             "| evaluation | cloths | start | max | final | max - final [pp] | moves made | moves to max | "
             "moves that lost coverage | ended | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in deployment_rows(spec, data):
        lines.append(f"| {d.label} | {d.cloths} | {d.start} | {d.max} | {d.final} | {d.gap} | {d.moves} | "
                     f"{d.to_max} | {d.lost} | {d.ended} | {d.verdict} |")
    groups = []
    for name in dep["evaluations"]:
        for method in sorted({e.method for e in data[name]}):
            eps = sorted((e for e in data[name] if e.method == method), key=lambda e: (e.cloth_set, e.index))
            groups.append((f"{method} [{name}]", eps))
            lines += ["", f"Per cloth, {method} [{name}]:", "",
                      "| cloth | start | max | final | max - final [pp] | moves made | moves to max | lost | ended |",
                      "|---|---|---|---|---|---|---|---|---|"]
            for e in eps:
                lines.append(f"| {e.cloth_set} {e.index} | {e.coverages[0]:.3f} | {e.coverages.max():.3f} | "
                             f"{e.coverages[-1]:.3f} | {(e.coverages.max() - e.coverages[-1]) * 100:.1f} | "
                             f"{len(e.coverages) - 1} | {int(np.argmax(e.coverages))} | {_lost(e)} | {e.stop} |")
    name = "results_deployment_coverage.png"
    plots = {name: lambda path, g=groups: plot_coverage(
        path, g, "deployed: coverage per interaction (an episode that ended keeps its last coverage)")}
    lines += ["", f"![deployed: coverage per interaction, mean and one standard error]({img_ref}/{name})", ""]
    return lines, plots


def main(argv: list[str] | None = None) -> int:
    """`qdp_report results ...` (the one report there is; the word keeps room for others)."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] != "results":
        print("usage: qdp_report results [--results DIR] [--out PAGE] [--check]  (the report of results/ as "
              "docs/results.md)", file=sys.stderr)
        return 2
    argv = argv[1:]
    parser = argparse.ArgumentParser(prog="qdp_report results", description=__doc__.split("\n\n")[0])
    root = repo_root() or Path.cwd()
    parser.add_argument("--results", type=Path, default=root / "results", help="folder with rows.yaml")
    parser.add_argument("--out", type=Path, default=root / "docs" / "results.md")
    parser.add_argument("--readme", type=Path, default=root / "README.md",
                        help="README whose results block gets the claims table")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if the page or a plot differs")
    args = parser.parse_args(argv)
    try:
        spec = yaml.safe_load((args.results / "rows.yaml").read_text())
        data = load_all(args.results, spec)
        img_dir = args.out.parent / "img"
        text, plots = render(spec, data, "img")
        readme = with_readme_block(args.readme.read_text(), readme_block(spec, data))
    except (OSError, ValueError, KeyError, yaml.YAMLError) as exc:
        print(f"qdp_report results: {exc}", file=sys.stderr)
        return 2
    if args.check:
        return check(args.out, img_dir, text, plots, args.readme, readme)
    img_dir.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    args.readme.write_text(readme)
    for name, write in plots.items():
        write(img_dir / name)
    print(f"qdp_report results: wrote {args.out}, {len(plots)} plots in {img_dir} and the table in {args.readme}")
    return 0


def check(out: Path, img_dir: Path, text: str, plots: dict, readme_path: Path, readme: str) -> int:
    import tempfile

    stale = [] if out.is_file() and out.read_text() == text else [str(out)]
    if readme_path.read_text() != readme:
        stale.append(f"{readme_path} (its results block)")
    with tempfile.TemporaryDirectory() as tmp:
        for name, write in plots.items():
            fresh = Path(tmp) / name
            write(fresh)
            old = cv2.imread(str(img_dir / name))
            if old is None or not np.array_equal(old, cv2.imread(str(fresh))):
                stale.append(str(img_dir / name))
    for path in stale:
        print(f"qdp_report results: {path} differs from what results/ gives; run `qdp_report results`",
              file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
