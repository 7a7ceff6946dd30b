"""qdp_evaluate (qdp_policy.evaluate): the paper's protocol is deterministic for a seed and writes its tables."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from qdp_policy.evaluate import EVAL_SETS, evaluate


def test_evaluation_is_deterministic_for_a_seed_and_writes_its_tables(tmp_path: Path) -> None:
    first = evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "a")
    again = evaluate(["random"], ["towel"], count=1, interactions=1, out=tmp_path / "b")
    assert first == again
    row = first[0]
    assert row["set"] == "towel" and row["method"] == "random" and row["episodes"] == 1
    assert 0.0 < row["max_coverage_mean"] <= 1.2 and row["improvement_mean"] >= 0.0
    for name in ("results.md", "results.csv", "episodes.csv", "coverage.png"):
        assert (tmp_path / "a" / name).stat().st_size > 0
    episodes = {}
    for run in ("a", "b"):
        with open(tmp_path / run / "episodes.csv") as f:
            episodes[run] = list(csv.DictReader(f))
    assert len(episodes["a"]) == 1
    # the pick and place of every interaction is recorded, (pick x, pick y, place x, place y) in metres,
    # and is the same for the same seed
    actions = [tuple(map(float, a.split(","))) for a in episodes["a"][0]["actions"].split()]
    assert len(actions) == len(episodes["a"][0]["thetas"].split()) == 1
    assert all(len(a) == 4 and all(abs(v) < 2.0 for v in a) for a in actions)
    assert actions[0][:2] != actions[0][2:]
    assert episodes["a"][0]["actions"] == episodes["b"][0]["actions"]


def test_table_one_cloths_are_evaluation_sets_with_their_own_seeds() -> None:
    assert {"towel", "napkin", "chequered_rag"} <= set(EVAL_SETS)
    seeds = [seed for _, seed in EVAL_SETS.values()]
    assert len(set(seeds)) == len(seeds)


def test_an_unknown_set_names_the_allowed_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown evaluation set 'tablecloth'; allowed"):
        evaluate(["random"], ["tablecloth"], count=1, interactions=1, out=tmp_path)
