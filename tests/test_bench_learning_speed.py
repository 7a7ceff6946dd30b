"""bench/learning_speed.py: what the full run and `--quick` measure (the plan; the measuring itself is the bench's)."""

from __future__ import annotations

import pytest
from bench_util import load_bench


@pytest.fixture(scope="module")
def speed():
    return load_bench("learning_speed")


def test_the_full_run_measures_every_physics_and_four_loop_rows(speed) -> None:
    run = speed.plan(quick=False, physics=None, loop_steps=None, asked=4.0)
    assert run.physics == ("training", "coarse", "coarsest", "default")
    assert run.loops == (("training", 4.0), ("coarse", 4.0), ("coarsest", 4.0),
                         ("coarsest", speed.LEARNER_BOUND_UPDATES))
    assert (run.env_steps, run.repeats, run.paper_repeats, run.loop_steps) == (20, 5, 5, 96)


def test_quick_measures_two_physics_one_loop_row_and_the_paper_network_once(speed) -> None:
    run = speed.plan(quick=True, physics=None, loop_steps=None, asked=4.0)
    assert run.physics == ("training", "coarsest")
    assert run.loops == (("coarsest", 4.0),)
    assert (run.env_steps, run.repeats, run.paper_repeats, run.loop_steps) == (4, 2, 1, 48)


def test_physics_given_choose_the_rows_quick_or_not(speed) -> None:
    assert speed.plan(True, ["training", "default"], None, 4.0).loops == (("training", 4.0),)
    assert speed.plan(True, ["default"], 40, 4.0).loops == ()
    assert speed.plan(True, ["default"], 40, 4.0).loop_steps == 40
    full = speed.plan(False, ["coarsest"], 136, 4.0)
    assert full.loops == (("coarsest", 4.0), ("coarsest", speed.LEARNER_BOUND_UPDATES))
    assert full.physics == ("coarsest",) and full.loop_steps == 136


def test_the_result_line_reports_the_bf16_learners_beside_the_fp32_ones(speed) -> None:
    results = {"default (CPU)": (393.0, 52.0), speed.BF16: (250.4, 52.0),
               "default (CPU), baseline: full-size maps": (383.0, 52.0),
               "default (CPU), baseline: contiguous": (513.0, 52.0)}
    mvp_ms = {(True, "fp32"): 1986.0, (False, "fp32"): 4372.0, (True, "bf16"): 1200.2}
    out = speed.result_fields({("training", 2): 736.0}, results, mvp_ms, 4.0)
    assert out["update_ms"] == "393" and out["update_ms_bf16"] == "250"
    assert out["mvp_update_ms"] == "1986" and out["mvp_update_ms_bf16"] == "1200"
    assert out["mvp_update_ms_contiguous"] == "4372" and out["inference13_ms"] == "52"
    assert out["env_steps_per_hour_per_core"] == "368" and "training_loop_steps_per_hour" not in out
