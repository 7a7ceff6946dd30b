"""The MVP baseline's acting (qdp_policy.core.mvp): candidates are on the cloth, in falling value, always valid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_policy_observation import scene_observation

from qdp_policy.core.mvp import MvpConfig, MvpNet, MvpPolicy, NoValidAction, downsample, theta_index, unwarp_pixel, warp
from qdp_policy.core.replay import Batch
from qdp_policy.core.train_config import TrainConfig

CFG = MvpConfig(channels=(4, 8), rotations=4, scales=(1.0, 2.0))


def policy(cfg: MvpConfig = CFG, seed: int = 0) -> MvpPolicy:
    torch.manual_seed(seed)
    spec = TrainConfig().action.spec(TrainConfig().primitives())
    return MvpPolicy(MvpNet(cfg), cfg, spec, theta_index(spec, cfg.theta_value), torch.device("cpu"))


@pytest.mark.parametrize("epsilon", [0.0, 1.0])
def test_every_action_picks_the_cloth_and_places_in_the_workspace(epsilon: float) -> None:
    obs = scene_observation()[0]
    rng = np.random.default_rng(1)
    mvp = policy()
    for _ in range(5):
        a = mvp.act(obs, rng, epsilon=epsilon)
        assert a.random == (epsilon == 1.0)
        assert obs.pick_mask()[a.pick_uv[1], a.pick_uv[0]]
        assert obs.workspace_mask[a.place_uv[1], a.place_uv[0]]
        assert np.all(np.isfinite(a.goal.pick_m)) and np.all(np.isfinite(a.goal.place_m))


def test_greedy_takes_the_best_valid_candidate_even_when_the_net_prefers_the_table() -> None:
    """An untrained net's best values lie off the cloth (the failure that killed training workers)."""
    obs = scene_observation()[0]
    mvp = policy()
    gray, pm, _ = downsample(obs, CFG.image_side_px)
    values = mvp.values(gray)
    a = mvp.act(obs, np.random.default_rng(0), epsilon=0.0)
    on_cloth = np.stack([warp(pm, ang, s, nearest=True) for ang, s in CFG.transforms])
    assert values.max() > values[on_cloth].max()  # the unmasked best is off the cloth
    chosen = values[a.transform, a.pick_uv_warped[1], a.pick_uv_warped[0]]
    assert chosen >= np.quantile(values[on_cloth], 0.9)
    better = np.argwhere(on_cloth & (values > chosen))
    for k, v, u in better:  # every on-cloth candidate of higher value is invalid
        assert mvp._candidate(obs, int(k), (int(u), int(v)), pm, obs.pick_mask()) is None
    u, v = unwarp_pixel(a.pick_uv_warped, CFG.image_side_px, *CFG.transforms[a.transform])
    assert pm[round(v), round(u)]


def test_no_cloth_in_view_is_a_no_valid_action_error() -> None:
    obs = scene_observation()[0]
    blank = dataclasses.replace(obs, cloth_mask=np.zeros_like(obs.cloth_mask))
    with pytest.raises(NoValidAction, match="no valid pick"):
        policy().act(blank, np.random.default_rng(0), epsilon=0.0)


def mvp_batch(rng: np.random.Generator, b: int, d: int, reward: np.ndarray | None = None) -> Batch:
    """A batch of `b` MVP transitions on random (d, d) images, every pixel on the cloth (`reward` random unless
    given)."""
    gray, pick = rng.random((b, d, d), dtype=np.float32), rng.integers(0, d, (b, 2))
    reward = rng.random(b, dtype=np.float32) if reward is None else reward
    unused = np.zeros((b, 2), np.int64)  # MVP's place and copy index play no part in its update
    masks = np.ones((b, d, d), bool)
    return Batch(gray, pick, unused, unused[:, 0], reward, rng.random((b, d, d), dtype=np.float32), masks, masks,
                 np.zeros(b, np.float32))


def test_the_mvp_learner_trains_channels_last_and_matches_the_default_layout() -> None:
    from qdp_policy.core.mvp import MvpLearner

    cfg = dataclasses.replace(CFG, image_side_px=32, target_transforms=2)
    fast = MvpLearner(cfg, 0.5, 1e-3, 10.0, 100, torch.device("cpu"), seed=2)
    plain = MvpLearner(cfg, 0.5, 1e-3, 10.0, 100, torch.device("cpu"), seed=2, channels_last=False)
    assert any(not m.weight.is_contiguous() for m in fast.net.modules() if isinstance(m, torch.nn.Conv2d))
    assert all(m.weight.is_contiguous() for m in plain.net.modules() if isinstance(m, torch.nn.Conv2d))
    rng = np.random.default_rng(0)
    for _ in range(3):
        batch = mvp_batch(rng, 4, 32)
        assert fast.update(batch)["loss"] == pytest.approx(plain.update(batch)["loss"], rel=1e-4, abs=1e-6)
    for a, b in zip(fast.net.parameters(), plain.net.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
