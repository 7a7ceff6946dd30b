"""Config overrides (`--set`) and offline training from a saved run (the architecture comparison)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from qdp_common.config import ConfigError
from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from qdp_policy.core.replay import ReplayBuffer, Transition
from qdp_policy.core.train_config import load_train_config
from qdp_policy.tools.offline import prefix_size, train_offline

# --- overrides ----------------------------------------------------------------------------------------------


def test_overrides_change_the_config_and_the_theta_count() -> None:
    cfg = load_train_config(None, ["action.primitive=drag", "action.parameter=duration_s",
                                   "net.architecture=f2f", "epsilon_decay_env_steps=600"])
    assert (cfg.action.primitive, cfg.action.parameter, cfg.net.architecture) == ("drag", "duration_s", "f2f")
    assert cfg.epsilon_decay_env_steps == 600
    assert cfg.net.num_theta == len(cfg.primitives().durations_s)
    assert load_train_config().action.primitive == "pick_and_place"  # the file itself is untouched


@pytest.mark.parametrize("override, message", [
    ("action.primitiv=drag", r"unknown key\(s\) \['primitiv'\].*after the overrides"),
    ("nosuch.key=1", r"nosuch is not a section.*sections: \['action', 'mvp'|nosuch is not a section"),
    ("action.primitive=wobble", r"unknown primitive 'wobble'"),
    ("net.architecture=resnet", r"net\.architecture = 'resnet' is unknown"),
    ("total_env_steps=many", r"total_env_steps: expected int"),
    ("no_equals_sign", r"must look like section\.key=value"),
    ("net.channels=[16, 32", r"not valid YAML"),
])
def test_bad_override_is_a_config_error(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_train_config(None, [override])


# --- offline training ---------------------------------------------------------------------------------------


def test_prefix_follows_the_online_learner() -> None:
    """Update k of the online learner happens once warmup + k / rate steps were collected."""
    assert prefix_size(0, 64, 4.0, 937) == 64
    assert prefix_size(4, 64, 4.0, 937) == 65
    assert prefix_size(5, 64, 4.0, 937) == 66
    assert prefix_size(10**6, 64, 4.0, 937) == 937
    assert prefix_size(3, 0, 0.0, 50) == 50


def make_source_run(root: Path, cfg, n: int, capacity: int | None = None) -> Path:
    """A run directory like qdp_train leaves: checkpoint.pt (policy of cfg.net) and replay.npz of n
    transitions whose reward is high only where the pick lies in the image's left half."""
    from qdp_policy.core.nets import QdpNet

    side = cfg.net.image_side_px
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(capacity or n, side)
    for _ in range(n):
        gray = rng.random((side, side), dtype=np.float32)
        pick = (int(rng.integers(0, side)), int(rng.integers(0, side)))
        buf.add(Transition(gray, pick, (int(rng.integers(0, side)), int(rng.integers(0, side))),
                           int(rng.integers(0, cfg.net.num_theta)), 0.6 if pick[0] < side // 2 else 0.1,
                           gray, np.ones((side, side), bool), np.ones((side, side), bool), False))
    root.mkdir(parents=True)
    buf.save(root / "replay.npz")
    save_checkpoint(root / "checkpoint.pt", net_state=QdpNet(cfg.net).state_dict(), net_config=cfg.net,
                    action=cfg.action.spec(cfg.primitives()), counters={"env_steps": n, "updates": 12})
    return root


@pytest.fixture(scope="module")
def small_cfg():
    return load_train_config(None, ["net.image_side_px=64", "warmup_env_steps=8", "sdqn.batch_size=8"])


@pytest.mark.parametrize("architecture", ["unet", "f2f", "mvp"])
def test_offline_training_writes_a_checkpoint_of_the_architecture(tmp_path: Path, small_cfg,
                                                                   architecture: str) -> None:
    import dataclasses

    source = make_source_run(tmp_path / "src", small_cfg, 40)
    cfg = dataclasses.replace(small_cfg, net=dataclasses.replace(small_cfg.net, architecture=architecture))
    path = train_offline(cfg, source, tmp_path / "out")
    payload = load_checkpoint(path)
    assert payload["net_config"].architecture == architecture
    assert payload["counters"]["updates"] == 12  # the source run's count by default
    assert payload["counters"]["env_steps"] == 40
    assert payload["train_config"]["offline_from"] == str(source)


def test_offline_training_learns_the_replay(tmp_path: Path, small_cfg) -> None:
    """After training, the pick Q-map ranks the rewarded (left) half above the other."""
    from qdp_policy.core.nets import QdpNet

    source = make_source_run(tmp_path / "src", small_cfg, 64)
    path = train_offline(small_cfg, source, tmp_path / "out", updates=150)
    net = QdpNet(small_cfg.net)
    net.load_state_dict(load_checkpoint(path)["net"])
    with torch.no_grad():
        q = net.pick(torch.rand(16, 1, 64, 64, generator=torch.Generator().manual_seed(3))).q_pick
    side = small_cfg.net.image_side_px
    assert q[:, :, : side // 2].mean() > q[:, :, side // 2:].mean() + 0.5


def test_offline_refuses_another_action(tmp_path: Path, small_cfg) -> None:
    source = make_source_run(tmp_path / "src", small_cfg, 40)
    other = load_train_config(None, ["net.image_side_px=64", "action.parameter=duration_s"])
    with pytest.raises(CheckpointError, match="theta indices would mean other values"):
        train_offline(other, source, tmp_path / "out", updates=2)


def test_offline_refuses_another_reward(tmp_path: Path, small_cfg) -> None:
    """The source records no sdqn.reward (a run from before the option): its replay holds coverage rewards."""
    source = make_source_run(tmp_path / "src", small_cfg, 40)
    other = load_train_config(None, ["net.image_side_px=64", "sdqn.reward=coverage_change"])
    with pytest.raises(CheckpointError, match="rewards are 'coverage', the config asks for 'coverage_change'"):
        train_offline(other, source, tmp_path / "out", updates=2)


def test_offline_refuses_a_run_without_replay(tmp_path: Path, small_cfg) -> None:
    source = make_source_run(tmp_path / "src", small_cfg, 40)
    (source / "replay.npz").unlink()
    with pytest.raises(CheckpointError, match="replay.npz is missing"):
        train_offline(small_cfg, source, tmp_path / "out", updates=2)


def test_offline_refuses_a_wrapped_replay(tmp_path: Path, small_cfg) -> None:
    source = make_source_run(tmp_path / "src", small_cfg, 40, capacity=30)
    with pytest.raises(ValueError, match="has wrapped"):
        train_offline(small_cfg, source, tmp_path / "out", updates=2)


def test_offline_cli_reports_errors_without_a_traceback(tmp_path: Path, capsys) -> None:
    from qdp_policy.tools.offline import main

    assert main(["--from-run", str(tmp_path / "none"), "--run-dir", str(tmp_path / "out")]) == 2
    assert "--from-run" in (err := capsys.readouterr().err) and "does not exist" in err
    (tmp_path / "none").mkdir()
    assert main(["--from-run", str(tmp_path / "none"), "--run-dir", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "replay.npz is missing" in err and len(err.splitlines()) == 1 and not (tmp_path / "out").exists()
