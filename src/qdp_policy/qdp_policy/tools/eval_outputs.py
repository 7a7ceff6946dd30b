"""What qdp_evaluate writes to its --out folder: results.md, results.csv, episodes.csv, moves.csv, coverage.png."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from qdp_common import cli
from qdp_policy.core.episodes import Episode, write_episodes, write_moves
from qdp_policy.core.stats import format_pm, standard_error
from qdp_policy.tools.report_plots import plot_curves


def summarise(results: list[Episode]) -> list[dict]:
    """One row per (set, method), sorted by set then method: the means over its cloths, the standard deviations
    (`_std`, ddof 0) and standard errors (`_se`, ddof 1; NaN for one cloth) of the max coverage and the
    improvement, the median parameter, the moves and the share of moves whose grasp held."""
    rows = []
    keys = sorted({(r.method, r.cloth_set) for r in results}, key=lambda k: (k[1], k[0]))
    for method, cloth_set in keys:
        sel = [r for r in results if r.method == method and r.cloth_set == cloth_set]
        mx = np.array([r.max_coverage for r in sel])
        imp = np.array([r.improvement for r in sel])
        final = np.array([r.final for r in sel])
        thetas = [t for r in sel for t in r.thetas]
        rows.append({"set": cloth_set, "method": method, "episodes": len(sel),
                     "max_coverage_mean": mx.mean(), "max_coverage_std": mx.std(),
                     "improvement_mean": imp.mean(), "improvement_std": imp.std(),
                     "final_coverage_mean": final.mean(), "start_mean": np.mean([r.start for r in sel]),
                     "theta_median": float(np.median(thetas)) if thetas else float("nan"),
                     "moves_mean": float(np.mean([len(r.thetas) for r in sel])),
                     "grasp_rate": sum(r.grasps for r in sel) / max(1, sum(len(r.thetas) for r in sel)),
                     "max_coverage_se": standard_error(mx), "improvement_se": standard_error(imp)})
    return rows


def write_outputs(out: Path, results: list[Episode], rows: list[dict], header: str) -> None:
    """The evaluation's files in `out`: `rows` (from `summarise`) as results.csv and, under `header`, the table of
    results.md; the episodes as episodes.csv and moves.csv; their mean coverage curves as coverage.png. They are
    written beside `out` and moved into it together when all are complete (qdp_common.cli.staged): a failure
    leaves `out` as it was, never a partial CSV that qdp_compare would read as a complete evaluation."""
    if not results or not rows:
        raise ValueError("no episodes to write: an evaluation has one cloth or more")
    with cli.staged(Path(out), directory=True) as partial:
        _write_files(partial, results, rows, header)


def _write_files(out: Path, results: list[Episode], rows: list[dict], header: str) -> None:
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    write_episodes(out / "episodes.csv", results)
    write_moves(out / "moves.csv", results)
    lines = [header, "",
             "| set | method | episodes | start | max coverage ± SE | improvement ± SE | final | moves | median theta "
             "| grasps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['set']} | {row['method']} | {row['episodes']} | {row['start_mean']:.3f} | "
                     f"{format_pm(row['max_coverage_mean'], row['max_coverage_se'], '.3f')} | "
                     f"{format_pm(row['improvement_mean'], row['improvement_se'])} | "
                     f"{row['final_coverage_mean']:.3f} | {row['moves_mean']:.1f} | {row['theta_median']:g} | "
                     f"{row['grasp_rate']:.2f} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    plot_curves(out / "coverage.png", results)
