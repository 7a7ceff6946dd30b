"""The training environment, the training config and `qdp_train` end to end.

The environment runs the real PyBullet cloth (the 12 x 12 training mesh); a reset takes about a second, a
pick-and-place step about five, so the steps and the training run are marked slow.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml

from qdp_common.config import ConfigError
from qdp_common.paths import config_dir
from qdp_common.workspace import Workspace
from qdp_policy.core.checkpoint import load_checkpoint
from qdp_policy.core.env import ClothEnv
from qdp_policy.core.inference import PolicyRunner
from qdp_policy.core.nets import NetConfig, QdpNet
from qdp_policy.core.policy import QdpPolicy
from qdp_policy.core.replay import ReplayBuffer
from qdp_policy.core.train_config import NODE_NAME, TrainConfig, load_train_config
from qdp_primitives.core.primitives import PrimitiveGoal

torch.set_num_threads(1)  # tiny nets gain nothing from threads; the machine's cores belong to training

SIDE_PX = 128
TRAIN = TrainConfig()


@pytest.fixture(scope="module")
def env() -> Iterator[ClothEnv]:
    with ClothEnv(TRAIN.sim_config(), TRAIN.primitives(), SIDE_PX, episode_steps=2) as e:
        yield e


# --- the environment ---------------------------------------------------------------------------------------
def test_reset_crumples_the_cloth_and_is_seeded(env: ClothEnv) -> None:
    obs = env.reset(np.random.default_rng(3))
    first = env.coverage()
    assert first < 0.9, f"a reset cloth should be crumpled, coverage {first:.2f}"
    assert env.start_coverage == first and env.steps == 0 and not env.done
    assert obs.gray.shape == obs.depth_m.shape == (SIDE_PX, SIDE_PX)
    assert obs.pick_mask().sum() > 50, "the crumpled cloth lies inside the workspace, in view"
    env.reset(np.random.default_rng(4))
    other = env.coverage()
    obs_again = env.reset(np.random.default_rng(3))
    assert env.coverage() == first, "the same seed must give the same cloth"
    assert other != first
    np.testing.assert_array_equal(obs_again.cloth_mask, obs.cloth_mask)


def test_rejected_goal_moves_nothing(env: ClothEnv) -> None:
    env.reset(np.random.default_rng(5))
    before = env.world.vertices().copy()
    goal = PrimitiveGoal("pick_and_place", np.array([0.1, 0.0, 0.0]), np.array([0.5, 0.0, 0.0]),
                         lift_height_m=0.1, duration_s=10.0)
    obs, reward, info = env.step(goal)
    assert info.rejected is not None and "pick_m" in info.rejected
    assert reward == info.coverage_before == info.coverage_after == pytest.approx(env.start_coverage)
    np.testing.assert_array_equal(env.world.vertices(), before)
    assert obs.gray.shape == (SIDE_PX, SIDE_PX) and env.steps == 1


@pytest.mark.slow
def test_random_step_gives_a_coverage_reward(env: ClothEnv) -> None:
    obs = env.reset(np.random.default_rng(6))
    spec = TRAIN.action.spec(TRAIN.primitives())
    tiny = NetConfig(image_side_px=SIDE_PX, channels=(4, 8), crop_px=8, crop_channels=(4,), num_theta=spec.num_values)
    policy = QdpPolicy(QdpNet(tiny), spec, torch.device("cpu"))
    rng = np.random.default_rng(0)
    for _ in range(env.episode_steps):
        action = policy.act(obs, rng, epsilon=1.0)
        obs, reward, info = env.step(action.goal)
        assert info.rejected is None, info.rejected
        assert np.isfinite(reward) and 0.0 <= reward <= 1.2
        assert reward == pytest.approx(info.coverage_after) and reward == pytest.approx(env.coverage())
        assert obs.gray.shape == (SIDE_PX, SIDE_PX) and obs.gray.dtype == np.float32
        assert info.sim_s > 0
    assert env.done


# --- the training config -----------------------------------------------------------------------------------
def repo_params() -> dict[str, Any]:
    return yaml.safe_load((config_dir() / "train.yaml").read_text())[NODE_NAME]["ros__parameters"]


def write_config(path: Path, params: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump({NODE_NAME: {"ros__parameters": params}}))
    return path


def test_repository_config_loads() -> None:
    cfg = load_train_config()
    assert cfg.net.num_theta == cfg.action.spec(cfg.primitives()).num_values
    assert cfg.sdqn.reward_scale == 10.0  # the paper's
    assert cfg.net.image_side_px == cfg.sim_config().camera.policy_side_px
    assert cfg.sim_config().physics.grid_per_edge == cfg.sim.grid_per_edge


@pytest.mark.parametrize("name", ["train_paper.yaml", "train_mvp.yaml", "train_8x8.yaml"])
def test_every_training_config_of_the_repository_loads(name: str) -> None:
    """The other training YAMLs load strictly too, and each changes what its header says it changes."""
    path = Path(__file__).resolve().parents[1] / "config" / name
    cfg, base = load_train_config(path), load_train_config()
    assert cfg.net.num_theta == cfg.action.spec(cfg.primitives()).num_values
    changed = {"train_paper.yaml": cfg.net != base.net and cfg.total_env_steps == 40_000,
               "train_mvp.yaml": cfg.method == "mvp" and cfg.sdqn == base.sdqn,
               "train_8x8.yaml": cfg.sim.grid_per_edge == 8 and cfg.net == base.net}
    assert changed[name]


def test_theta_count_follows_the_action(tmp_path: Path) -> None:
    params = repo_params()
    params["action"] = {**params["action"], "parameter": "duration_s"}
    cfg = load_train_config(write_config(tmp_path / "t.yaml", params))
    assert cfg.net.num_theta == len(cfg.primitives().durations_s)


@pytest.mark.parametrize("edit, message", [
    (lambda p: p.update(learning_rate=0.1), r"unknown key\(s\) \['learning_rate'\]"),
    (lambda p: p["net"].update(depth=3), r"\.net: unknown key\(s\) \['depth'\]"),
    (lambda p: p["sdqn"].update(gamma=1.5), r"\.sdqn: sdqn\.gamma = 1\.5"),
    (lambda p: p["net"].update(stem_stride=3), r"net\.stem_stride = 3"),
    (lambda p: p.update(workers=0), "workers = 0"),
    (lambda p: p.update(total_env_steps="many"), r"total_env_steps: expected int"),
    (lambda p: p.update(epsilon_start=0.001), "epsilon_start"),
    (lambda p: p["action"].update(primitive="drag"), r"\.action: drag cannot learn 'lift_height_m'"),
    (lambda p: p["action"].update(fixed_duration_s=10.5), r"\.action: fixed duration_s = 10\.5"),
])
def test_bad_config_is_a_config_error_naming_the_field(tmp_path: Path, edit, message: str) -> None:
    params = copy.deepcopy(repo_params())
    edit(params)
    path = write_config(tmp_path / "bad.yaml", params)
    with pytest.raises(ConfigError, match=message) as info:
        load_train_config(path)
    assert str(path) in str(info.value)


# --- qdp_train ---------------------------------------------------------------------------------------------
def test_train_reports_a_bad_config_without_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from qdp_policy.tools.train import main

    params = repo_params()
    params["sdqn"] = {**params["sdqn"], "gamma": 2.0}
    assert main(["--run-dir", str(tmp_path / "run"), "--config", str(write_config(tmp_path / "b.yaml", params))]) == 2
    assert "sdqn.gamma = 2.0" in capsys.readouterr().err


def test_resume_without_a_checkpoint_says_so(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from qdp_policy.tools.train import main

    assert main(["--run-dir", str(tmp_path / "run"), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and str(tmp_path / "run" / "checkpoint.pt") in err


@pytest.mark.slow
def test_tiny_training_run_and_resume(tmp_path: Path) -> None:
    from qdp_policy.tools.train import main

    params = repo_params()
    params.update(total_env_steps=12, workers=1, warmup_env_steps=4, checkpoint_every_env_steps=4, episode_steps=5,
                  epsilon_decay_env_steps=8, weight_sync_every_updates=2, updates_per_env_step=1.0, device="cpu")
    params["net"] = {**params["net"], "image_side_px": 64, "channels": [4, 8], "crop_px": 8, "crop_channels": [4],
                     "theta_hidden": 16}
    params["sdqn"] = {**params["sdqn"], "batch_size": 4}
    config = write_config(tmp_path / "tiny.yaml", params)
    run = tmp_path / "run"
    assert main(["--run-dir", str(run), "--config", str(config)]) == 0
    payload = load_checkpoint(run / "checkpoint.pt")
    counters = payload["counters"]
    assert counters["env_steps"] == 12
    assert 0 < counters["updates"] <= 12 - 4 + 1
    assert counters["episodes"] + counters["failed_episodes"] >= 2
    assert payload["target"] is not None and payload["optimizer"] is not None
    assert payload["train_config"]["total_env_steps"] == 12
    replay = ReplayBuffer(100, 64)
    replay.load(run / "replay.npz")
    assert len(replay) == 12

    exported = tmp_path / "policy.pt"
    # no --config: the resumed run keeps the recorded one (a 64 px net: config/train.yaml's would be refused)
    assert main(["--run-dir", str(run), "--resume", "--total-env-steps", "16", "--export", str(exported)]) == 0
    resumed = load_checkpoint(run / "checkpoint.pt")["counters"]
    assert resumed["env_steps"] == 16 and resumed["resumes"] == 1
    assert resumed["updates"] > counters["updates"]
    replay.load(run / "replay.npz")
    assert len(replay) == 16 and replay.total_added == 16
    runner = PolicyRunner.from_checkpoint(exported, device="cpu", workspace=Workspace())
    assert runner.counters["env_steps"] == 16
    assert load_checkpoint(exported)["optimizer"] is None
