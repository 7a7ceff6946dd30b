"""The episode record and its files (qdp_policy.core.episodes), and the statistics over episodes (core.stats)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from qdp_policy.core.episodes import EPISODE_COLUMNS, Episode, move_record, read_episodes, write_episodes, write_moves
from qdp_policy.core.stats import format_pm, pair, standard_error

REPO = Path(__file__).resolve().parents[1]


def test_the_writer_writes_the_schema_as_the_committed_files_hold_it(tmp_path: Path) -> None:
    e = Episode("qdp(x)", "normal", 3, np.array([0.25, 0.512345, 0.5]), np.array([[0.5, -0.1, 0.61234, 0.0]]),
                np.array([1.23456]), np.array([0.1]), "target_coverage", grasps=1, wall_s=12.34)
    write_episodes(tmp_path / "episodes.csv", [e])
    assert (tmp_path / "episodes.csv").read_bytes() == (
        b"method,set,index,coverages,thetas,grasps,wall_s,actions,q_values,stop\r\n"
        b"qdp(x),normal,3,0.2500 0.5123 0.5000,0.1,1,12.3,\"0.5000,-0.1000,0.6123,0.0000\",1.2346,target_coverage\r\n")
    (back,) = read_episodes(tmp_path)
    assert (back.method, back.cloth_set, back.index, back.stop, back.grasps, back.wall_s) == (
        "qdp(x)", "normal", 3, "target_coverage", 1, 12.3)
    assert back.coverages.tolist() == [0.25, 0.5123, 0.5] and back.improvement == pytest.approx(0.2623)
    cut = Episode("qdp(x)", "normal", 3, np.array([0.25]))  # as a stop rule derives it: no grasps, no time
    with pytest.raises(ValueError, match="only an episode as run is written"):
        write_episodes(tmp_path / "cut.csv", [cut])


@pytest.mark.parametrize("folder", sorted(p.parent.name for p in (REPO / "results").glob("*/episodes.csv")))
def test_every_committed_episodes_csv_reads_and_writes_back_to_its_own_rows(folder: str, tmp_path: Path) -> None:
    """The reader and the writer are one schema: a committed file read and written again gives its text back, row
    for row and column for column (a file from before the `stop` column gains it, with the budget)."""
    path = REPO / "results" / folder / "episodes.csv"
    write_episodes(tmp_path / "episodes.csv", read_episodes(path))
    with path.open(newline="") as fh:
        original = list(csv.reader(fh))
    with (tmp_path / "episodes.csv").open(newline="") as fh:
        again = list(csv.reader(fh))
    assert [row[:len(original[0])] for row in again] == original
    if tuple(original[0]) == EPISODE_COLUMNS:
        assert (tmp_path / "episodes.csv").read_bytes() == path.read_bytes()
    else:
        assert {row[-1] for row in again[1:]} == {"max_interactions"}


def test_moves_csv_writes_each_move_with_six_decimals(tmp_path: Path) -> None:
    from qdp_policy.core.env import StepInfo
    from qdp_primitives.core.primitives import PrimitiveGoal

    goal = PrimitiveGoal("pick_and_place", np.array([0.5, 0.0, 0.0125]), np.array([0.6, 0.0, 0.0]),
                         lift_height_m=0.1, duration_s=10.0)
    info = StepInfo(0.3, 0.45, True, grasp_distance_m=0.004, failure="lift: tracking error 0.06 m")
    e = Episode("random", "towel", 0, np.array([0.3, 0.45]), moves=(move_record(1, 0.1, goal, info),))
    write_moves(tmp_path / "moves.csv", [e])
    header, row = (tmp_path / "moves.csv").read_text().splitlines()
    assert header.startswith("method,set,index,step,theta,pick_z_m,coverage_before,coverage_after,grasp,")
    assert row.startswith("random,towel,0,1,0.100000,0.012500,0.300000,0.450000,1,0.004000,")
    assert row.endswith(",lift: tracking error 0.06 m,,")


def test_pairing_is_per_cloth_over_the_cloths_both_evaluated() -> None:
    def ep(method: str, cloth_set: str, index: int, start: float, best: float) -> Episode:
        return Episode(method, cloth_set, index, np.array([start, best]))

    a = [ep("a", "normal", 1, 0.2, 0.6), ep("a", "large", 0, 0.3, 0.4), ep("a", "normal", 0, 0.1, 0.5)]
    b = [ep("b", "normal", 0, 0.1, 0.2), ep("b", "normal", 1, 0.2, 0.3), ep("b", "normal", 2, 0.2, 0.9)]
    p = pair(a, b)
    assert p.cloths == [("normal", 0), ("normal", 1)]  # sorted; each side's extra cloth left out
    assert p.diff == pytest.approx([0.3, 0.3])
    assert pair(a, b, "final").a == pytest.approx([0.5, 0.6])
    with pytest.raises(ValueError, match="unknown claim metric 'best'"):
        pair(a, b, "best")
    assert standard_error(np.array([1.0, 2.0, 3.0])) == pytest.approx(1 / np.sqrt(3))
    assert np.isnan(standard_error(np.array([1.0])))
    assert format_pm(0.5, 0.0123) == "+0.500 ± 0.012" and format_pm(0.5, float("nan"), ".3f") == "0.500"
    assert format_pm(12.34, 1.25, "+.1f") == "+12.3 ± 1.2"
