"""bench/learning_speed.py: what the full run and `--quick` measure, the on-paper hours and the RESULT line (the
measuring itself is the bench's)."""

from __future__ import annotations

import pytest

from bench_util import load_bench


@pytest.fixture(scope="module")
def speed():
    return load_bench("learning_speed")


def test_the_full_run_measures_every_physics_alone_and_on_ray(speed) -> None:
    run = speed.plan(quick=False, physics=None, loop_steps=None)
    assert run.physics == run.ray_physics == ("training", "coarse", "coarsest", "default")
    assert (run.env_steps, run.repeats, run.paper_repeats, run.loop_steps, run.cluster) == (12, 5, 5, 64, True)


def test_quick_measures_the_coarsest_on_ray_and_the_default_alone(speed) -> None:
    run = speed.plan(quick=True, physics=None, loop_steps=None, cluster=False)
    assert run.physics == ("coarsest", "default") and run.ray_physics == ("coarsest",)
    assert (run.env_steps, run.repeats, run.paper_repeats, run.loop_steps, run.cluster) == (3, 2, 1, 16, False)
    assert speed.plan(True, ["default"], 40).ray_physics == ()
    assert speed.plan(True, ["default"], 40).loop_steps == 40


def test_paper_hours_come_from_the_actors_until_the_learner_sets_the_pace(speed) -> None:
    # 500 steps/h per actor, 2 cores: 1000 steps/h, 40 h; the learner (250 ms x 4 updates) takes 3600 steps/h
    hours, learner = speed.paper_hours(500.0, 2, 250.0, 4.0)
    assert hours == pytest.approx(40.0) and not learner
    # 256 cores would bring 128 000 steps/h; the learner takes 3600: 40 000 / 3600 h, learner-bound
    hours, learner = speed.paper_hours(500.0, 256, 250.0, 4.0)
    assert hours == pytest.approx(40_000 / 3600) and learner


def test_the_result_line_reports_ray_overhead_loop_share_and_the_learners(speed) -> None:
    results = {"default (CPU)": (393.0, 52.0), speed.BF16: (250.4, 52.0),
               "default (CPU), baseline: full-size maps": (383.0, 52.0),
               "default (CPU), baseline: contiguous": (513.0, 52.0), "paper/ASR-sized": (31600.0, 900.0)}
    mvp_ms = {(True, "fp32"): 1986.0, (False, "fp32"): 4372.0, (True, "bf16"): 1200.2}
    rates = {("coarsest", "alone"): {"rate": 1000.0},
             ("coarsest", "ray", 2): {"rate": 1960.0, "idle_s": 0.01, "step_s": 2.0},
             ("coarsest", "loop", "embedded", 2): {"rate": 1900.0, "done_per_asked": 0.98}}
    out = speed.result_fields(rates, results, mvp_ms)
    assert out["coarsest_env_alone_steps_per_hour"] == "1000" and out["coarsest_ray2_overhead_pct"] == "0.50"
    assert out["coarsest_loop2_vs_alone_pct"] == "95" and out["coarsest_loop2_updates_done_per_asked"] == "0.98"
    assert out["update_ms"] == "393" and out["update_ms_bf16"] == "250" and out["paper_update_ms"] == "31600"
    assert out["mvp_update_ms_contiguous"] == "4372" and out["inference13_ms"] == "52"
    assert "coarsest_cluster_loop2_steps_per_hour" not in out
