"""`theta_branches`: an episode's first move also runs with every other theta value from its start rebuilt from its
seed, so replay holds every value's outcome from one state and place (the simulator's counterfactuals)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_policy_ray import SMALL

PHYSICS = ["sim.grid_per_edge=8", "sim.time_step_s=0.004", "sim.grasp_radius_m=0.07"]
SEED = [5, 6, 7]


def _worker(branches: float):
    from qdp_policy.core.train_config import load_train_config
    from qdp_policy.tools.actor import EnvWorker

    cfg = load_train_config(None, [*SMALL, *PHYSICS, f"theta_branches={branches}"])
    return EnvWorker(0, cfg.to_dict(), None, SEED)


def test_a_branched_first_move_holds_every_other_value_from_the_same_start_and_leaves_the_episode_as_it_was() -> None:
    branched, plain = _worker(1.0), _worker(0.0)
    try:
        weights = [{k: v for k, v in plain.net.state_dict().items()}]
        branched.net.load_state_dict(weights[0])
        first, base = branched.step(weights, 0, 0.0), plain.step(weights, 0, 0.0)
        main, reference = first["data"], base["data"]
        # the move itself is the unbranched worker's, bit for bit
        for key in ("gray", "next_gray", "pick_uv", "place_uv", "theta"):
            assert np.array_equal(main[key], reference[key]), key
        assert main["info"]["coverage_after"] == reference["info"]["coverage_after"]
        assert base["branches"] == []

        spec = branched.policy.spec
        branches = first["branches"]
        assert sorted(b["theta"] for b in branches) == sorted(set(range(spec.num_values)) - {main["theta"]})
        for b in branches:
            assert np.array_equal(b["gray"], main["gray"]) and b["pick_uv"] == main["pick_uv"]
            assert b["place_uv"] == main["place_uv"] and b["branch"] and not b["episode_end"]
            assert b["info"]["coverage_before"] == main["info"]["coverage_before"]
        outcomes = {round(b["info"]["coverage_after"], 6) for b in branches} | {round(main["reward"], 6)}
        assert len(outcomes) > 1, "every height gave the same coverage: the branches did not run their values"

        # a branch is what its value does when the same move is played with it from the start built afresh
        probe = branches[-1]
        forced = _worker(0.0)
        try:
            forced.net.load_state_dict(weights[0])
            act = forced.policy.act

            def act_with_probe_theta(obs, rng, **kwargs):
                a = act(obs, rng, **kwargs)
                return dataclasses.replace(a, theta=probe["theta"], goal=spec.goal(a.pick_m, a.place_m,
                                                                                   probe["theta"]))

            forced.policy.act = act_with_probe_theta
            alone = forced.step(weights, 0, 0.0)["data"]
        finally:
            forced.close()
        assert alone["theta"] == probe["theta"] and np.array_equal(alone["next_gray"], probe["next_gray"])
        assert alone["info"]["coverage_after"] == probe["info"]["coverage_after"]

        # the episode goes on from the chosen value's outcome, unbranched
        second = branched.step(weights, 0, 0.0)
        assert second["episode_start"] is None and second["branches"] == []
        assert second["data"]["info"]["coverage_before"] == pytest.approx(main["info"]["coverage_after"], abs=1e-12)
    finally:
        branched.close()
        plain.close()


def test_the_learner_stores_a_branch_as_an_env_step_outside_the_episode(tmp_path) -> None:
    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config(None, [*SMALL, "theta_branches=1.0"])
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False)
    side = cfg.net.image_side_px
    try:
        def data(theta: int, before: float, after: float, end: bool = False, branch: bool = False) -> dict:
            img = np.zeros((side, side), np.float32)
            return {"gray": img, "pick_uv": (3, 4), "place_uv": (9, 9), "theta": theta, "reward": after,
                    "next_gray": img, "next_pick_mask": img > 0, "next_workspace_mask": img == 0, "done": False,
                    "episode_end": end, "random": branch, "theta_random": branch, "branch": branch,
                    "info": {"coverage_before": before, "coverage_after": after, "grasp_success": True},
                    "start_coverage": before}

        trainer.start_episode(0)
        trainer.add_branch(data(0, 0.3, 0.9, branch=True))
        record = trainer.add(0, data(2, 0.3, 0.4, end=True))
        assert len(trainer.buffer) == 2
        assert (trainer.counters.env_steps, trainer.counters.branch_steps, trainer.counters.episodes) == (2, 1, 1)
        assert record["max"] == 0.4 and record["theta_entropy_bits"] == 0.0  # the branch is not the episode's
    finally:
        trainer.close()

