"""What makes theta learnable: per-sub-action exploration (theta tried with the greedy pick and place at a rate of
its own) and a theta-net that knows the place it values (`net.theta_sees_place`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_policy_checkpoint import CPU, D_PX, NET, SPEC, make_net
from test_policy_observation import scene_observation

from qdp_policy.core.nets import QdpNet, crop_at
from qdp_policy.core.policy import QdpPolicy
from qdp_policy.core.sdqn import greedy, q3_at

PLACE_NET = dataclasses.replace(NET, theta_sees_place=True)


@pytest.fixture(scope="module")
def obs():
    return scene_observation(D_PX)[0]


# --- per-sub-action exploration ----------------------------------------------------------------------------
def test_theta_exploration_draws_theta_alone_at_its_rate_with_the_greedy_pick_and_place(obs) -> None:
    policy = QdpPolicy(make_net(), SPEC, CPU)
    greedy = policy.act(obs, np.random.default_rng(0), angle_deg=30.0)
    rng = np.random.default_rng(1)
    n, rate = 400, 0.3
    actions = [policy.act(obs, rng, angle_deg=30.0, theta_epsilon=rate) for _ in range(n)]
    drawn = [a for a in actions if a.theta_random]
    assert not any(a.random for a in actions)
    # Binomial(400, 0.3): mean 120, sd 9.2; +-4 sd
    assert 83 <= len(drawn) <= 157, len(drawn)
    for a in actions:  # pick and place stay the greedy ones, whether theta was drawn or not
        assert (a.pick_uv, a.place_uv) == (greedy.pick_uv, greedy.place_uv)
    for a in actions:
        if not a.theta_random:
            assert a.theta == greedy.theta
    counts = np.bincount([a.theta for a in drawn], minlength=SPEC.num_values)
    assert (counts > 0).all(), counts  # every value is tried (each has chance 1/5 per draw)
    assert counts.max() < 0.45 * len(drawn), counts  # uniform, not the greedy value


def test_no_theta_exploration_draws_no_random_number(obs) -> None:
    """theta_epsilon = 0 leaves the generator where today's policy leaves it: runs stay bit for bit."""
    policy = QdpPolicy(make_net(), SPEC, CPU)
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(3):
        policy.act(obs, a, epsilon=0.3)
        policy.act(obs, b, epsilon=0.3, theta_epsilon=0.0)
    assert a.random() == b.random()


def test_a_random_action_is_not_also_a_theta_draw(obs) -> None:
    policy = QdpPolicy(make_net(), SPEC, CPU)
    rng = np.random.default_rng(3)
    actions = [policy.act(obs, rng, epsilon=1.0, theta_epsilon=1.0) for _ in range(20)]
    assert all(a.random and not a.theta_random for a in actions)


# --- the place-aware theta-net -------------------------------------------------------------------------------
def _q3(net: QdpNet, s: torch.Tensor, pick: torch.Tensor, place: torch.Tensor, upsample: bool = True) -> torch.Tensor:
    picked = net.pick(s, upsample=upsample)
    w, q2 = net.place(s, picked, crop_at(s, pick, net.cfg.crop_px), pick, upsample=upsample)
    return net.theta(s, picked, w, q2, pick, place)


@torch.no_grad()
def test_the_place_aware_theta_net_values_theta_differently_at_another_place() -> None:
    s = torch.rand(1, 1, D_PX, D_PX, generator=torch.Generator().manual_seed(2))
    pick = torch.tensor([[20, 30]])
    near, far = torch.tensor([[24, 30]]), torch.tensor([[55, 8]])
    aware = make_net(PLACE_NET)
    assert not torch.allclose(_q3(aware, s, pick, near), _q3(aware, s, pick, far))
    paper = make_net(NET)  # the paper's theta-net ignores the place it is given
    torch.testing.assert_close(_q3(paper, s, pick, near), _q3(paper, s, pick, far))


@torch.no_grad()
def test_q3_at_the_greedy_pick_and_place_is_the_greedy_q3() -> None:
    s = torch.rand(2, 1, D_PX, D_PX, generator=torch.Generator().manual_seed(4))
    masks = torch.ones(2, D_PX, D_PX, dtype=torch.bool)
    for cfg in (NET, PLACE_NET):
        net = make_net(cfg).eval()
        best = greedy(net, s, masks, masks)
        torch.testing.assert_close(q3_at(net, s, best.pick_uv, best.place_uv), best.q_theta)


@torch.no_grad()
def test_the_place_aware_theta_net_reads_the_stem_maps_as_the_upsampled_ones() -> None:
    s = torch.rand(2, 1, D_PX, D_PX, generator=torch.Generator().manual_seed(4))
    pick, place = torch.tensor([[20, 30], [5, 60]]), torch.tensor([[40, 12], [33, 33]])
    net = make_net(PLACE_NET)
    torch.testing.assert_close(_q3(net, s, pick, place, upsample=False), _q3(net, s, pick, place), rtol=1e-5,
                               atol=1e-6)


def test_the_place_aware_theta_net_refuses_to_run_without_the_place() -> None:
    net = make_net(PLACE_NET)
    s = torch.rand(1, 1, D_PX, D_PX)
    pick = torch.tensor([[20, 30]])
    picked = net.pick(s)
    w, q2 = net.place(s, picked, crop_at(s, pick, net.cfg.crop_px))
    with pytest.raises(ValueError, match="theta_sees_place"):
        net.theta(s, picked, w, q2)


def test_the_paper_theta_net_keeps_its_weights_when_the_option_exists() -> None:
    """Adding the option leaves a default net's parameters (and so every checkpoint's) as they were."""
    default = {k: v.shape for k, v in make_net(NET).state_dict().items()}
    aware = {k: v.shape for k, v in make_net(PLACE_NET).state_dict().items()}
    assert set(default) == set(aware)
    changed = {k for k in default if default[k] != aware[k]}
    assert changed == {"theta_head.conv.0.weight", "theta_head.fc.0.weight"}


# --- training with them --------------------------------------------------------------------------------------
def test_a_place_aware_learner_values_the_stored_place_and_fits_a_fixed_batch() -> None:
    """The learner's Q3 is the stored action's (its place included): the stem-map path gives the full one's values,
    and updates on one batch lower the theta loss."""
    from test_policy_sdqn import NET as SMALL
    from test_policy_sdqn import hand_batch

    from qdp_policy.core.sdqn import SdqnConfig, SdqnLearner

    cfg = dataclasses.replace(SMALL, theta_sees_place=True)
    stem = SdqnLearner(cfg, SdqnConfig(learning_rate=1e-2, reward_scale=1.0, target_update_every=100_000), CPU,
                       seed=5)
    full = SdqnLearner(cfg, SdqnConfig(), CPU, seed=5, stem_maps=False)
    batch = hand_batch(reward=[0.1, 0.5, 0.9, 0.3], done=[1.0, 1.0, 1.0, 1.0], seed=4)
    for a, b in zip(stem.q_values(batch), full.q_values(batch)):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    moved = batch._replace(place_uv=(batch.place_uv + 9) % SMALL.image_side_px)
    assert not torch.allclose(stem.q_values(batch)[2], stem.q_values(moved)[2])
    first = stem.update(batch)["loss_theta"]
    for _ in range(60):
        last = stem.update(batch)["loss_theta"]
    assert last < 0.2 * first, (first, last)


def test_theta_entropy_of_the_training_log() -> None:
    from qdp_policy.core.learner import theta_entropy_bits

    assert theta_entropy_bits([2, 2, 2]) == 0.0
    assert theta_entropy_bits([0, 1, 2, 3]) == pytest.approx(2.0)
    assert theta_entropy_bits([0, 0, 1, 1]) == pytest.approx(1.0)
    assert np.isnan(theta_entropy_bits([]))


@pytest.mark.parametrize(("changes", "message"), [
    ({"theta_epsilon": -0.1}, "theta_epsilon = -0.1 must be in"),
    ({"theta_epsilon": 1.5}, "theta_epsilon = 1.5 must be in"),
    ({"theta_epsilon": 0.2, "method": "mvp"}, "needs method qdp"),
    ({"theta_branches": -0.1}, "theta_branches = -0.1 must be in"),
    ({"theta_branches": 1.5}, "theta_branches = 1.5 must be in"),
    ({"theta_branches": 0.5, "method": "mvp"}, "theta_branches = 0.5 needs method qdp"),
])
def test_theta_exploration_options_are_checked(changes: dict, message: str) -> None:
    from qdp_policy.core.train_config import TrainConfig

    with pytest.raises(ValueError, match=message):
        TrainConfig(**changes)
