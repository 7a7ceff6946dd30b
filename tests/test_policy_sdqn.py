"""The SDQN learner (TD target, greedy masking, updates), the replay buffer and the action spec."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from qdp_common.workspace import Workspace
from qdp_policy.core.actions import ActionSpec, median_value
from qdp_policy.core.nets import NetConfig, QdpNet
from qdp_policy.core.replay import Batch, ReplayBuffer, Transition
from qdp_policy.core.sdqn import (
    SdqnConfig,
    SdqnLearner,
    cpu_flags,
    epsilon_at,
    greedy,
    learner_autocast,
    precision_warnings,
)
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import GoalError, validate

torch.set_num_threads(1)  # tiny nets gain nothing from threads; the machine's cores belong to training

D_PX = 32
K = 3
CPU = torch.device("cpu")
NET = NetConfig(image_side_px=D_PX, channels=(4, 8), stem_stride=2, crop_px=8, crop_channels=(4,), theta_hidden=16,
                num_theta=K)


def box_mask(u0: int, u1: int, v0: int, v1: int, batch: int = 1) -> np.ndarray:
    """(batch, D, D) bool, True on columns u0..u1-1 and rows v0..v1-1."""
    mask = np.zeros((batch, D_PX, D_PX), bool)
    mask[:, v0:v1, u0:u1] = True
    return mask


def hand_batch(reward: list[float], done: list[float], seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    b = len(reward)
    return Batch(
        gray=rng.random((b, D_PX, D_PX), dtype=np.float32), pick_uv=rng.integers(0, D_PX, (b, 2)),
        place_uv=rng.integers(0, D_PX, (b, 2)), theta=rng.integers(0, K, b), reward=np.array(reward, np.float32),
        next_gray=rng.random((b, D_PX, D_PX), dtype=np.float32), next_pick_mask=box_mask(10, 20, 10, 20, b),
        next_workspace_mask=box_mask(4, 28, 4, 28, b), done=np.array(done, np.float32))


def set_constant_theta_head(net: QdpNet, values: list[float]) -> None:
    """Make Q3 == `values` for every input: the theta-net's last layer has zero weights and this bias."""
    last = net.theta_head.fc[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor(values))


# --- the TD target -----------------------------------------------------------------------------------------
def test_td_target_on_a_hand_made_batch() -> None:
    learner = SdqnLearner(NET, SdqnConfig(gamma=0.9, reward_scale=10.0), CPU)
    set_constant_theta_head(learner.target, [0.5, 2.0, -1.0])  # max Q3' = 2.0
    batch = hand_batch(reward=[0.25, 0.5, 1.0], done=[0.0, 1.0, 0.0])
    y = learner.td_target(batch)
    # y = 10 r + 0.9 (1 - done) 2.0; the terminal transition gets no bootstrap.
    torch.testing.assert_close(y, torch.tensor([2.5 + 1.8, 5.0, 10.0 + 1.8]), rtol=0, atol=1e-5)


def test_td_target_bootstraps_from_the_target_network_not_the_online_one() -> None:
    learner = SdqnLearner(NET, SdqnConfig(gamma=0.5, reward_scale=1.0), CPU)
    set_constant_theta_head(learner.target, [1.0, 3.0, 2.0])
    set_constant_theta_head(learner.net, [100.0, 100.0, 100.0])
    y = learner.td_target(hand_batch(reward=[0.0, 0.2], done=[0.0, 0.0]))
    torch.testing.assert_close(y, torch.tensor([1.5, 1.7]), rtol=0, atol=1e-6)


def test_q_values_read_the_stored_pixels_of_each_map() -> None:
    learner = SdqnLearner(NET, SdqnConfig(), CPU)
    batch = hand_batch(reward=[0.1, 0.2], done=[0.0, 0.0])
    batch = batch._replace(pick_uv=np.array([[3, 20], [30, 1]]), place_uv=np.array([[0, 31], [17, 9]]),
                           theta=np.array([2, 0]))
    q1, q2, q3 = learner.q_values(batch)
    gray = torch.as_tensor(batch.gray)[:, None]
    with torch.no_grad():
        full_q1 = learner.net.pick(gray).q_pick
    # (u, v) is (column, row): Q1 of sample 0 is row 20, column 3.
    torch.testing.assert_close(q1.detach(), torch.stack([full_q1[0, 20, 3], full_q1[1, 1, 30]]))
    assert q2.shape == q3.shape == (2,)


# --- greedy sub-actions respect the masks ------------------------------------------------------------------
@pytest.fixture(scope="module")
def net() -> QdpNet:
    torch.manual_seed(3)
    return QdpNet(NET).eval()


def unmasked_argmax(q: torch.Tensor) -> tuple[int, int]:
    flat = int(q.flatten().argmax())
    return flat % D_PX, flat // D_PX


@torch.no_grad()
def test_pick_lands_in_the_pick_mask_and_place_in_the_workspace(net: QdpNet) -> None:
    gray = torch.rand(1, 1, D_PX, D_PX)
    free_u, free_v = unmasked_argmax(net.pick(gray).q_pick[0])
    # A pick mask that excludes where the unmasked Q1 peaks, so that ignoring it would show.
    u0 = 2 if free_u >= D_PX // 2 else D_PX // 2 + 2
    pick_mask, ws_mask = box_mask(u0, u0 + 6, 5, 12), box_mask(u0, u0 + 12, 3, 28)
    choice = greedy(net, gray, torch.as_tensor(pick_mask), torch.as_tensor(ws_mask))
    pu, pv = choice.pick_uv[0].tolist()
    assert pick_mask[0, pv, pu], f"pick {(pu, pv)} outside the pick mask"
    assert (pu, pv) != (free_u, free_v)
    q1 = net.pick(gray).q_pick[0]
    assert q1[pv, pu] == q1[torch.as_tensor(pick_mask[0])].max(), "the best pick inside the mask"
    lu, lv = choice.place_uv[0].tolist()
    assert ws_mask[0, lv, lu], f"place {(lu, lv)} outside the workspace mask"
    assert choice.theta.shape == (1,) and 0 <= int(choice.theta) < K
    assert choice.value == choice.q_theta.max()


@torch.no_grad()
def test_place_keeps_the_minimum_distance_from_the_pick(net: QdpNet) -> None:
    gray = torch.rand(3, 1, D_PX, D_PX)
    pick_mask = np.zeros((3, D_PX, D_PX), bool)
    picks = [(10, 10), (20, 5), (25, 25)]
    for b, (u, v) in enumerate(picks):
        pick_mask[b, v, u] = True
    ws_mask = np.zeros_like(pick_mask)
    for b, (u, v) in enumerate(picks):
        ws_mask[b, max(v - 4, 0):v + 5, max(u - 4, 0):u + 5] = True  # a 9 x 9 box: most of it is too close
    choice = greedy(net, gray, torch.as_tensor(pick_mask), torch.as_tensor(ws_mask), min_place_distance_px=4)
    for b, (u, v) in enumerate(picks):
        assert tuple(choice.pick_uv[b].tolist()) == (u, v)
        lu, lv = choice.place_uv[b].tolist()
        assert ws_mask[b, lv, lu]
        assert (lu - u) ** 2 + (lv - v) ** 2 >= 16, f"place {(lu, lv)} within 4 px of pick {(u, v)}"


@torch.no_grad()
def test_empty_pick_mask_falls_back_to_the_workspace(net: QdpNet) -> None:
    gray = torch.rand(2, 1, D_PX, D_PX)
    pick_mask = box_mask(0, 0, 0, 0, 2)
    pick_mask[1, 3, 3] = True  # the second sample keeps its own mask
    ws_mask = box_mask(20, 30, 20, 30, 2)
    choice = greedy(net, gray, torch.as_tensor(pick_mask), torch.as_tensor(ws_mask))
    u, v = choice.pick_uv[0].tolist()
    assert ws_mask[0, v, u]
    assert choice.pick_uv[1].tolist() == [3, 3]


# --- learning ----------------------------------------------------------------------------------------------
def test_updates_fit_a_fixed_batch() -> None:
    """With the target network frozen (never synced) the TD target is a fixed regression target, so the loss
    must fall; it must fall below what the best constant output can reach, so that the net fits each sample
    and not only the mean. (Syncing every step would chase a moving target and prove nothing.)"""
    cfg = SdqnConfig(learning_rate=1e-2, reward_scale=1.0, gamma=0.5, target_update_every=100_000, batch_size=4)
    wider = dataclasses.replace(NET, channels=(8, 16), crop_channels=(8,), theta_hidden=32)  # margin over seeds
    learner = SdqnLearner(wider, cfg, CPU, seed=0)
    batch = hand_batch(reward=[0.1, 0.5, 0.9, 0.3], done=[0.0, 0.0, 0.0, 0.0], seed=1)
    y = learner.td_target(batch)
    history = [learner.update(batch) for _ in range(40)]
    torch.testing.assert_close(learner.td_target(batch), y, msg="the frozen target network must not move")
    constant_loss = 3 * float(torch.nn.functional.huber_loss(torch.full_like(y, float(y.mean())), y))
    first, last = history[0]["loss"], history[-1]["loss"]
    assert last < 0.3 * first, f"loss {first:.3f} -> {last:.3f}"
    assert last < constant_loss, f"loss {last:.3f} not below the constant predictor's {constant_loss:.3f}"
    for head in ("loss_pick", "loss_place", "loss_theta"):
        assert history[-1][head] < history[0][head], head
    assert learner.updates == 40


def test_target_network_is_synced_every_n_updates() -> None:
    learner = SdqnLearner(NET, SdqnConfig(learning_rate=1e-2, target_update_every=3), CPU)
    batch = hand_batch(reward=[0.5, 0.7], done=[0.0, 0.0])

    def same() -> bool:
        return all(torch.equal(a, b) for a, b in zip(learner.net.state_dict().values(),
                                                      learner.target.state_dict().values()))

    assert same()
    for n in range(1, 7):
        learner.update(batch)
        assert same() == (n % 3 == 0), f"after update {n}"
    assert not any(p.requires_grad for p in learner.target.parameters())


def test_epsilon_schedule() -> None:
    assert epsilon_at(0, 1.0, 0.01, 100) == 1.0
    assert epsilon_at(100, 1.0, 0.01, 100) == pytest.approx(0.01)
    assert epsilon_at(50, 1.0, 0.0, 100) == pytest.approx(0.5)
    assert epsilon_at(10_000, 1.0, 0.01, 100) == pytest.approx(0.01)
    assert epsilon_at(-5, 1.0, 0.01, 100) == 1.0
    assert epsilon_at(0, 1.0, 0.2, 0) == 0.2


@pytest.mark.parametrize("changes, field", [
    ({"gamma": 1.0}, "sdqn.gamma"), ({"learning_rate": 0.0}, "sdqn.learning_rate"),
    ({"batch_size": 0}, "sdqn.batch_size"), ({"target_update_every": 0}, "sdqn.target_update_every"),
    ({"reward_scale": 0.0}, "sdqn.reward_scale"), ({"precision": "fp16"}, "sdqn.precision"),
])
def test_sdqn_config_names_the_bad_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        SdqnConfig(**changes)


# --- the replay buffer -------------------------------------------------------------------------------------
def transition(i: int, side: int = D_PX, seed: int = 0) -> Transition:
    rng = np.random.default_rng(seed + i)
    return Transition(gray=np.full((side, side), i / 10, np.float32), pick_uv=(i, i + 1), place_uv=(i + 2, i + 3),
                      theta=i % K, reward=float(i), next_gray=rng.random((side, side), dtype=np.float32),
                      next_pick_mask=rng.random((side, side)) < 0.3, next_workspace_mask=rng.random((side, side)) < 0.6,
                      done=i % 2 == 1)


def test_ring_overwrites_the_oldest() -> None:
    buffer = ReplayBuffer(3, D_PX)
    for i in range(5):
        buffer.add(transition(i))
    assert (len(buffer), buffer.total_added, buffer.next_index) == (3, 5, 2)
    batch = buffer.gather(np.arange(3))
    np.testing.assert_array_equal(batch.reward, [3.0, 4.0, 2.0])  # slots 0 and 1 were overwritten by 3 and 4
    np.testing.assert_array_equal(batch.pick_uv, [[3, 4], [4, 5], [2, 3]])
    np.testing.assert_allclose(batch.gray[:, 0, 0], [0.3, 0.4, 0.2], atol=1 / 510)
    np.testing.assert_array_equal(batch.done, [1.0, 0.0, 0.0])


def test_sample_shapes_and_dtypes() -> None:
    buffer = ReplayBuffer(10, D_PX)
    for i in range(4):
        buffer.add(transition(i))
    batch = buffer.sample(6, np.random.default_rng(0))
    assert batch.gray.shape == batch.next_gray.shape == (6, D_PX, D_PX)
    assert batch.gray.dtype == batch.next_gray.dtype == np.float32
    assert 0.0 <= batch.next_gray.min() and batch.next_gray.max() <= 1.0
    assert batch.next_pick_mask.dtype == batch.next_workspace_mask.dtype == bool
    assert batch.next_pick_mask.shape == (6, D_PX, D_PX)
    assert batch.pick_uv.shape == batch.place_uv.shape == (6, 2) and batch.pick_uv.dtype == np.int64
    assert batch.theta.shape == (6,) and batch.theta.dtype == np.int64
    assert batch.reward.dtype == batch.done.dtype == np.float32
    assert set(batch.reward.tolist()) <= {0.0, 1.0, 2.0, 3.0}, "only stored transitions are sampled"


def test_masks_survive_bit_packing_exactly() -> None:
    side = 13  # 169 bits: not a whole number of bytes
    buffer = ReplayBuffer(4, side)
    added = [transition(i, side) for i in range(4)]
    for t in added:
        buffer.add(t)
    batch = buffer.gather(np.arange(4))
    for b, t in enumerate(added):
        np.testing.assert_array_equal(batch.next_pick_mask[b], t.next_pick_mask)
        np.testing.assert_array_equal(batch.next_workspace_mask[b], t.next_workspace_mask)
        np.testing.assert_allclose(batch.next_gray[b], t.next_gray, atol=1 / 510)


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    buffer = ReplayBuffer(3, D_PX)
    for i in range(4):
        buffer.add(transition(i))
    path = tmp_path / "replay.npz"
    buffer.save(path)
    assert path.is_file() and not list(tmp_path.glob("*.tmp*"))
    loaded = ReplayBuffer(3, D_PX)
    loaded.load(path)
    assert (len(loaded), loaded.next_index, loaded.total_added) == (3, 1, 4)
    for a, b in zip(buffer.gather(np.arange(3)), loaded.gather(np.arange(3))):
        np.testing.assert_array_equal(a, b)
    loaded.add(transition(9))  # the ring goes on where it stopped: slot 1 (holding transition 1) goes next
    assert sorted(loaded.gather(np.arange(3)).reward.tolist()) == [2.0, 3.0, 9.0]
    with pytest.raises(ValueError, match=f"{path}.*32 px.*16 px"):
        ReplayBuffer(3, 16).load(path)


def test_bad_transitions_are_rejected() -> None:
    buffer = ReplayBuffer(3, D_PX)
    good = transition(0)
    bad_gray = Transition(**{**good.__dict__, "gray": np.zeros((D_PX, D_PX + 1), np.float32)})
    with pytest.raises(ValueError, match="gray has shape"):
        buffer.add(bad_gray)
    bad_mask = Transition(**{**good.__dict__, "next_workspace_mask": np.zeros((8, 8), bool)})
    with pytest.raises(ValueError, match="next_workspace_mask"):
        buffer.add(bad_mask)
    for reward in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="not finite"):
            buffer.add(Transition(**{**good.__dict__, "reward": reward}))
    assert len(buffer) == 0 and buffer.total_added == 0
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="capacity 0"):
        ReplayBuffer(0, D_PX)


# --- the action spec ---------------------------------------------------------------------------------------
PRIMITIVES = load_primitives_config().primitives
PICK_M = np.array([0.45, -0.05, 0.01])
PLACE_M = np.array([0.62, 0.12, 0.0])


def test_action_spec_validation_names_the_problem() -> None:
    with pytest.raises(ValueError, match="action.primitive = 'fold' is unknown"):
        ActionSpec(primitive="fold")
    with pytest.raises(ValueError, match="'lift_height_m' is not learnable for drag"):
        ActionSpec(primitive="drag", parameter="lift_height_m", fixed={})
    with pytest.raises(ValueError, match=r"action.fixed .* must give exactly \['duration_s'\]"):
        ActionSpec(fixed={})
    with pytest.raises(ValueError, match="action.fixed"):
        ActionSpec(fixed={"duration_s": 10.0, "mid_speed_mps": 0.1})
    with pytest.raises(ValueError, match="action.values"):
        ActionSpec(values=())
    with pytest.raises(ValueError, match="cannot learn 'mid_speed_mps'"):
        ActionSpec.for_primitive("pick_and_place", PRIMITIVES, "mid_speed_mps")
    with pytest.raises(ValueError, match=r"fixed duration_s = 10.5 is not one of .*every goal would be rejected"):
        ActionSpec.for_primitive("pick_and_place", PRIMITIVES, fixed={"duration_s": 10.5})


@pytest.mark.parametrize("primitive, parameter", [("pick_and_place", "lift_height_m"),
                                                  ("pick_and_place", "duration_s"), ("drag", "duration_s"),
                                                  ("dynamic", "mid_speed_mps")])
def test_every_theta_gives_a_goal_the_validator_accepts(primitive: str, parameter: str) -> None:
    spec = ActionSpec.for_primitive(primitive, PRIMITIVES, parameter)
    sets = {"lift_height_m": PRIMITIVES.lift_heights_m, "duration_s": PRIMITIVES.durations_s,
            "mid_speed_mps": PRIMITIVES.mid_speeds_mps}
    assert spec.values == sets[parameter]
    for index in range(spec.num_values):
        goal = spec.goal(PICK_M, PLACE_M, index)
        validate(goal, PRIMITIVES, Workspace())
        assert getattr(goal, parameter) == spec.values[index]
    with pytest.raises(GoalError, match="pick_m"):
        validate(spec.goal(np.array([0.1, 0.0, 0.0]), PLACE_M, 0), PRIMITIVES, Workspace())
    with pytest.raises(IndexError, match="theta index"):
        spec.parameters(spec.num_values)
    assert ActionSpec.from_dict(spec.to_dict()) == spec


def test_fixed_parameters_default_to_the_median() -> None:
    spec = ActionSpec.for_primitive("pick_and_place", PRIMITIVES, "duration_s")
    assert spec.fixed == {"lift_height_m": 0.3}
    assert median_value((10.0, 11.0, 12.0, 13.0, 14.0, 15.0)) == 12.0  # the lower median is a member
    assert ActionSpec.for_primitive("pick_and_place", PRIMITIVES, fixed={"duration_s": 14.0}).fixed == {
        "duration_s": 14.0}


def test_step_reward_is_the_paper_coverage_or_its_change() -> None:
    from qdp_policy.core.sdqn import recorded_reward, step_reward

    assert step_reward("coverage", 0.30, 0.45) == pytest.approx(0.45)  # C(s')/C_max, the paper's
    assert step_reward("coverage_change", 0.30, 0.45) == pytest.approx(0.15)
    assert step_reward("coverage_change", 0.45, 0.30) == pytest.approx(-0.15)
    with pytest.raises(ValueError, match="'delta' is not one of"):
        step_reward("delta", 0.3, 0.4)
    with pytest.raises(ValueError, match=r"sdqn.reward = 'delta' is not one of \['coverage', 'coverage_change'\]"):
        SdqnConfig(reward="delta")
    assert recorded_reward({"sdqn": {"gamma": 0.5}}) == "coverage"  # checkpoints from before the option
    assert recorded_reward({"sdqn": {"reward": "coverage_change"}}) == "coverage_change"


# --- the learner's memory layout ---------------------------------------------------------------------------
def test_the_learner_trains_channels_last_and_matches_the_default_layout() -> None:
    fast = SdqnLearner(NET, SdqnConfig(), CPU, seed=3)
    plain = SdqnLearner(NET, SdqnConfig(), CPU, seed=3, channels_last=False)
    convs = [m.weight for m in fast.net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert convs and all(w.is_contiguous(memory_format=torch.channels_last) and not w.is_contiguous()
                         for w in convs if w.shape[1] > 1 and w.shape[-1] > 1)
    assert all(m.weight.is_contiguous() for m in plain.net.modules() if isinstance(m, torch.nn.Conv2d))
    for seed in range(3):  # the same updates, up to float rounding
        batch = hand_batch(reward=[0.1, 0.5, 0.9, 0.3], done=[0.0, 0.0, 1.0, 0.0], seed=seed)
        assert fast.update(batch)["loss"] == pytest.approx(plain.update(batch)["loss"], rel=1e-4, abs=1e-6)
    for a, b in zip(fast.net.parameters(), plain.net.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
    # what the learner saves loads into the inference network (default layout) and gives the same maps
    infer = QdpNet(NET)
    infer.load_state_dict(fast.net.state_dict())
    gray = torch.as_tensor(hand_batch([0.0], [0.0]).gray)[:, None]
    with torch.no_grad():
        torch.testing.assert_close(infer.pick(gray).q_pick, fast.net.pick(gray).q_pick, rtol=1e-4, atol=1e-5)


def test_the_learner_reads_q_off_the_stem_maps_as_off_the_upsampled_ones() -> None:
    """`stem_maps` (the default) reads Q1 and Q2 at the stored pixels without up-sampling the maps: the same loss
    and the same updates as reading the full-size maps, to float rounding, edge pixels included."""
    stem = SdqnLearner(NET, SdqnConfig(), CPU, seed=5)
    full = SdqnLearner(NET, SdqnConfig(), CPU, seed=5, stem_maps=False)
    batch = hand_batch(reward=[0.1, 0.5, 0.9, 0.3], done=[0.0, 0.0, 1.0, 0.0], seed=4)
    batch = batch._replace(pick_uv=np.array([[0, 0], [D_PX - 1, D_PX - 1], [0, D_PX - 1], [13, 6]]),
                           place_uv=np.array([[D_PX - 1, 0], [1, 30], [16, 17], [0, 0]]))
    for a, b in zip(stem.q_values(batch), full.q_values(batch)):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for seed in range(3):
        step = batch if seed == 0 else hand_batch(reward=[0.2, 0.4], done=[0.0, 1.0], seed=seed)
        assert stem.update(step)["loss"] == pytest.approx(full.update(step)["loss"], rel=1e-4, abs=1e-6)
    for a, b in zip(stem.net.parameters(), full.net.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_a_bf16_learner_keeps_float32_q_values_and_fits_a_fixed_batch_as_the_fp32_one() -> None:
    """`precision` "bf16" runs the update's convolutions in bfloat16 (autocast) but reads float32 Q-values out of
    float32 heads: the same values as the float32 learner to bfloat16's rounding (not to its 1/128 steps, which would
    tie most of a Q-map's pixels), float32 weights, and a loss that falls on a fixed batch as the float32 one's does."""
    cfg = SdqnConfig(learning_rate=1e-2, reward_scale=1.0, gamma=0.5, target_update_every=100_000, batch_size=4)
    wider = dataclasses.replace(NET, channels=(8, 16), crop_channels=(8,), theta_hidden=32)
    half = SdqnLearner(wider, dataclasses.replace(cfg, precision="bf16"), CPU, seed=0)
    full = SdqnLearner(wider, cfg, CPU, seed=0)
    batch = hand_batch(reward=[0.1, 0.5, 0.9, 0.3], done=[0.0, 0.0, 0.0, 0.0], seed=1)
    with torch.no_grad(), learner_autocast(CPU, "bf16"):
        q_half = half.q_values(batch)
        picked = half.net.pick(torch.as_tensor(batch.gray)[:, None])
    assert picked.features[-1].dtype == torch.bfloat16, "the U-Net must run in bfloat16 under the learner's autocast"
    assert picked.q_pick.dtype == torch.float32 and len(torch.unique(picked.q_pick[0])) > D_PX * D_PX // 2
    with torch.no_grad():
        q_full = full.q_values(batch)
    for a, b in zip(q_half, q_full):
        assert a.dtype == torch.float32
        torch.testing.assert_close(a, b, rtol=0.03, atol=0.01)
    history = [half.update(batch) for _ in range(40)]
    reference = [full.update(batch) for _ in range(40)]
    assert all(p.dtype == torch.float32 for p in half.net.parameters())
    # the update itself ran in bfloat16: its first loss is the float32 one's but for rounding
    assert history[0]["loss"] != reference[0]["loss"]
    assert history[0]["loss"] == pytest.approx(reference[0]["loss"], rel=0.05)
    assert history[-1]["loss"] < 0.3 * history[0]["loss"], (history[0]["loss"], history[-1]["loss"])
    assert history[-1]["loss"] < 2 * reference[-1]["loss"] + 1e-3, (history[-1]["loss"], reference[-1]["loss"])
    # acting stays float32: outside the learner's update no autocast is left enabled
    assert not torch.is_autocast_enabled("cpu")


def test_an_mvp_learner_trains_in_bf16_too() -> None:
    from qdp_policy.core.mvp import MvpConfig, MvpLearner

    mvp = MvpConfig(image_side_px=32, channels=(4, 8), rotations=2, scales=(1.0,), target_transforms=2)
    with pytest.raises(ValueError, match="precision"):
        MvpLearner(mvp, 0.5, 1e-2, 1.0, 100_000, CPU, precision="half")
    learner = MvpLearner(mvp, 0.5, 1e-2, 1.0, 100_000, CPU, precision="bf16")
    from test_policy_mvp import mvp_batch

    batch = mvp_batch(np.random.default_rng(0), 4, 32, reward=np.array([0.1, 0.5, 0.9, 0.3], np.float32))
    losses = [learner.update(batch)["loss"] for _ in range(30)]
    assert losses[-1] < 0.5 * losses[0], losses
    fp32 = MvpLearner(mvp, 0.5, 1e-2, 1.0, 100_000, CPU)
    first = fp32.update(batch)["loss"]
    assert first != losses[0] and first == pytest.approx(losses[0], rel=0.05), "bf16 rounding, nothing more"
    assert all(p.dtype == torch.float32 for p in learner.net.parameters())


def test_a_bf16_run_is_warned_of_its_online_result_and_of_an_emulating_cpu(tmp_path: Path) -> None:
    """A run in bf16 is told that its one online test trained worse than float32, and, on a CPU without native
    bfloat16, that it is emulated there; fp32 runs are told nothing; an unknown precision is refused."""
    assert precision_warnings("fp32", CPU, flags=set()) == []
    native = precision_warnings("bf16", CPU, flags={"avx512f", "avx512_bf16"})
    assert len(native) == 1 and "float32" in native[0] and "docs/training.md" in native[0]
    emulated = precision_warnings("bf16", CPU, flags={"avx2", "avx512f"})
    assert len(emulated) == 2 and "emulates" in emulated[1]
    assert precision_warnings("bf16", torch.device("cuda"), flags=set()) == native
    with pytest.raises(ValueError, match="precision 'fp16' is not one of"):
        precision_warnings("fp16", CPU)
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx512_bf16\n\nprocessor\t: 1\nflags\t\t: fpu\n")
    assert cpu_flags(info) == {"fpu", "sse2", "avx512_bf16"}
    assert cpu_flags(tmp_path / "missing") is None
