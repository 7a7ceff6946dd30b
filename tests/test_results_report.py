"""docs/results.md, its plots and the README's results table are what `qdp_report results` makes of results/:
regenerating them from the committed CSVs changes nothing, and a changed CSV is caught."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def run(*args: str) -> int:
    from qdp_policy.tools.results import main

    return main(["results", *args])


def test_the_results_page_plots_and_readme_table_are_what_the_committed_csvs_give() -> None:
    assert run("--check") == 0, "run `qdp_report results` and commit docs/, README.md"


def test_a_changed_csv_makes_the_check_fail(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    results = tmp_path / "results"
    shutil.copytree(REPO / "results", results)
    docs = tmp_path / "docs"
    shutil.copytree(REPO / "docs", docs)
    readme = tmp_path / "README.md"
    shutil.copy(REPO / "README.md", readme)
    args = ("--results", str(results), "--out", str(docs / "results.md"), "--readme", str(readme))
    assert run(*args, "--check") == 0
    csv_path = next(results.glob("*/episodes.csv"))
    lines = csv_path.read_text().splitlines()
    lines[1] = lines[1].replace(",0.", ",0.9", 1)  # one coverage of the first episode changes
    csv_path.write_text("\n".join(lines) + "\n")
    assert run(*args, "--check") == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and f"{docs / 'results.md'}, " in err and "differ from what results/ gives" in err
    assert run(*args) == 0 and run(*args, "--check") == 0  # regenerating repairs it
    assert not [f for d in (tmp_path, docs, docs / "img") for f in d.iterdir() if ".partial-" in f.name]


def test_a_bad_argument_is_refused_before_anything_is_written(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A README without the results block is refused in one line, and the page and its plots stay as they were
    (every file is checked and made before any replaces its old version)."""
    docs = tmp_path / "docs"
    shutil.copytree(REPO / "docs", docs)
    before = {p: p.stat().st_mtime_ns for p in docs.rglob("*")}
    readme = tmp_path / "README.md"
    readme.write_text("# no results block here\n")
    assert run("--out", str(docs / "results.md"), "--readme", str(readme)) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"qdp_report: error: --readme: {readme} is not allowed (the README has no <!-- results:begin --> ... "
        "<!-- results:end --> block to write the results table into); expected a README with a "
        "<!-- results:begin --> ... <!-- results:end --> block"]
    assert {p: p.stat().st_mtime_ns for p in docs.rglob("*")} == before
    from qdp_policy.tools.results import main

    assert main(["nope"]) == 2 and "REPORT: nope is not allowed; expected results" in capsys.readouterr().err


def test_a_missing_evaluation_is_an_error_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    results = tmp_path / "results"
    shutil.copytree(REPO / "results", results)
    victim = next(p for p in sorted(results.iterdir()) if p.is_dir())
    shutil.rmtree(victim)
    assert run("--results", str(results), "--out", str(tmp_path / "r.md"), "--readme", str(REPO / "README.md"),
               "--check") == 2
    assert f"{victim}/episodes.csv does not exist" in capsys.readouterr().err


def test_verdicts_against_a_target_at_two_standard_errors() -> None:
    from qdp_policy.core.stats import verdict

    assert verdict(20.0, 2.0, 15) == "cleared"
    assert verdict(6.5, 3.2, 5) == "mean above target, not cleared at 2 SE"  # 2 SE above zero, not above 5
    assert verdict(6.0, 3.2, 5) == "mean above target, not cleared at 2 SE; level with zero at 2 SE"
    assert verdict(4.0, 1.0, 5) == "above zero at 2 SE, below target"
    assert verdict(1.6, 1.1, 0) == "level (within 2 SE of zero)"
    assert verdict(-1.6, 1.1, 0) == "level (within 2 SE of zero), mean below target"
    assert verdict(-7.3, 5.2, -5) == "level (within 2 SE of zero), mean below target"
    assert verdict(1.0, 3.0, 5) == "level (within 2 SE of zero), below target"
    assert verdict(-9.0, 2.0, 5) == "below zero at 2 SE"
    assert verdict(0.0, 0.0, 0) == "identical on every cloth"


def test_paired_differences_on_hand_made_episodes() -> None:
    from qdp_policy.core.episodes import Episode
    from qdp_policy.core.stats import method_stats, paired_pp

    def ep(method: str, index: int, coverages: list[float]) -> Episode:
        return Episode(method, "normal", index, np.array(coverages), None)

    a = [ep("a", 0, [0.2, 0.6, 0.5]), ep("a", 1, [0.3, 0.4, 0.7]), ep("a", 2, [0.1, 0.1, 0.2])]
    b = [ep("b", 0, [0.2, 0.3, 0.3]), ep("b", 1, [0.3, 0.5, 0.4]), ep("b", 2, [0.1, 0.3, 0.1])]
    mean, se, better, n = paired_pp(a, b)  # per cloth (0.4 - 0.1, 0.4 - 0.2, 0.1 - 0.2) x 100
    assert (n, better) == (3, 2)
    assert mean == pytest.approx(np.mean([30, 20, -10]))
    assert se == pytest.approx(np.std([30, 20, -10], ddof=1) / np.sqrt(3))
    stats = method_stats("a", "normal", a)
    assert (stats.start, stats.final_mean, stats.moves_to_max) == pytest.approx((0.2, 0.4667, 5 / 3), abs=1e-4)
    with pytest.raises(ValueError, match="two or more cloths"):
        paired_pp(a[:1], b[:1])


def test_the_deployment_summary_on_hand_made_episodes() -> None:
    """Start, max, final, max - final, moves, moves to max, moves that lost more than 1 pp, and why each ended."""
    from qdp_policy.core.episodes import Episode
    from qdp_policy.core.stats import gap_verdict, paired_pp
    from qdp_policy.tools.report_deployment import deployment_rows, render_deployment

    def ep(index: int, coverages: list[float], stop: str) -> Episode:
        return Episode("qdp(x)", "normal", index, np.array(coverages), None, stop=stop)

    data = {"d": [ep(0, [0.2, 0.6, 0.5, 0.7], "max_interactions"), ep(1, [0.3, 0.96], "target_coverage")]}
    spec = {"deployment": {"title": "Deployed", "about": "x", "evaluations": ["d"], "final_gap_target_pp": 5}}
    (row,) = deployment_rows(spec, data)
    assert row.cloths == 2 and row.start.startswith("0.250") and row.final.startswith("0.830")
    assert row.gap == "0.0 ± 0.0" and row.moves.startswith("2.0") and row.to_max.startswith("2.0")
    assert row.lost.startswith("0.5")  # 0.6 -> 0.5 lost 10 pp; nothing else lost
    assert row.ended == "max_interactions 1, target_coverage 1" and row.verdict == "met at 2 SE"
    lines, plots = render_deployment(spec, data, "img")
    assert "| normal 1 | 0.300 | 0.960 | 0.960 | 0.0 | 1 | 1 | 0 | target_coverage |" in lines
    assert list(plots) == ["results_deployment_coverage.png"]
    assert gap_verdict(4.0, 1.0, 5) == "mean within target, not at 2 SE" and gap_verdict(6.0, 0.1, 5) == "not met"
    final = [ep(0, [0.2, 0.6, 0.5], "x"), ep(1, [0.3, 0.5, 0.6], "x")]
    kept = [ep(0, [0.2, 0.6], "x"), ep(1, [0.3, 0.5], "x")]
    mean, _se, better, n = paired_pp(kept, final, "final")  # per cloth (0.6 - 0.5, 0.5 - 0.6) x 100
    assert (mean, better, n) == (pytest.approx(0.0), 1, 2)
    with pytest.raises(ValueError, match="unknown claim metric"):
        paired_pp(kept, final, "best")
