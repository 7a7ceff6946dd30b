"""bench/adaptation_headroom.py at tiny size on the training physics: one crumpled and one policy state swept over two
heights, rebuilt the same for every run, the policy's episode replayed to its coverage, the rows written as they go
and skipped on --resume; and the folded starts of qdp_policy.core.parameter_runs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from qdp_franka_sim.core.world import ClothWorld
from qdp_policy.core.parameter_runs import StartChanged, fold_fresh, make_goal, same_start
from qdp_policy.core.train_config import load_train_config
from qdp_policy.tools.headroom_report import read_runs, render_headroom

from bench_util import load_bench

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bench():
    return load_bench("adaptation_headroom")


def test_one_state_each_swept_twice_per_value_and_resumed(bench, tmp_path: Path, capsys) -> None:
    runs = bench.Bench("train", bench.PERTURB_MM)
    chosen = [("lift_height_m", "crumpled", bench.states("crumpled", 1, (1,)), [0.1, 0.5]),
              ("lift_height_m", "policy", bench.states("policy", 1, (1,)), [0.1, 0.5])]
    path = tmp_path / "headroom.csv"
    try:
        assert bench.sweep(runs, chosen, path, resume=False) == 8
        assert bench.sweep(runs, chosen, path, resume=True) == 0  # every run is in the CSV already
    finally:
        runs.close()
    assert "(equal)" in capsys.readouterr().out  # the replay reproduced the episode's coverage at step 1
    rows = read_runs(path)
    assert len(rows) == 8 and not any(r["problem"] for r in rows)
    for state in ("crumpled:7000000", "policy:7300000:1"):
        mine = [r for r in rows if r["state"] == state]
        assert len({r["start_coverage"] for r in mine}) == 1  # the same start for every run
        assert all(np.isfinite(float(r["gain_pp"])) for r in mine)
    assert {r["actor"] for r in rows} == {"scripted", "policy"}
    assert "| crumpled | scripted | 1 (1) |" in render_headroom(path)


def test_a_folded_start_is_rebuilt_the_same_and_covers_less_than_flat(bench) -> None:
    sim = load_train_config(bench.PHYSICS["train"]).sim_config()
    ranges = dataclasses.replace(sim.cloth, size_preset="normal")
    with ClothWorld(sim) as world:
        cloth = ranges.sample(np.random.default_rng(11))
        world.reset(cloth)
        flat = world.coverage()
        first = None
        for _ in range(2):
            assert fold_fresh(world, np.random.default_rng(11), ranges, "diagonal") == cloth
            first = same_start(world, first, "folded")
        assert world.coverage() < flat - 0.15
        world.reset(cloth)
        with pytest.raises(StartChanged, match="differs from its first build"):
            same_start(world, first, "flat against folded")


def test_make_goal_refuses_a_parameter_it_does_not_sweep() -> None:
    pick, place = np.array([0.5, 0.0, 0.0]), np.array([0.6, 0.0, 0.0])
    assert make_goal("dynamic", "mid_speed_mps", 0.3, pick, place).mid_speed_mps == 0.3
    with pytest.raises(ValueError, match="drag.lift_height_m is not a swept parameter"):
        make_goal("drag", "lift_height_m", 0.3, pick, place)
