"""The results page's deployment section (qdp_report): the deployed system's evaluations, each episode, and the
summary against the target on max - final (qdp_policy.tools.results)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_policy.core.episodes import Episode
from qdp_policy.core.stats import format_pm, gap_verdict, standard_error
from qdp_policy.tools.report_plots import plot_coverage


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
                return format_pm(float(arr.mean()), standard_error(arr), fmt)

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
