"""Checkpoints (round trip, clear errors), the deployed PolicyRunner and QdpPolicy acting on observations."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from test_policy_observation import WORKSPACE, scene_observation
from test_policy_sdqn import transition

from qdp_policy.core.actions import ActionSpec
from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from qdp_policy.core.inference import Decision, PolicyRunner, write_untrained_checkpoint
from qdp_policy.core.nets import NetConfig, QdpNet, crop_at
from qdp_policy.core.observation import angles_deg, rotate
from qdp_policy.core.policy import QdpPolicy, min_place_distance_px, place_region
from qdp_policy.core.replay import Batch
from qdp_policy.core.sdqn import SdqnConfig, SdqnLearner
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import validate

torch.set_num_threads(1)  # tiny nets gain nothing from threads; the machine's cores belong to training

D_PX = 64
CPU = torch.device("cpu")
SPEC = ActionSpec()  # P-n-P learning the height: 5 values
NET = NetConfig(image_side_px=D_PX, channels=(4, 8), stem_stride=2, crop_px=8, crop_channels=(4,), theta_hidden=16,
                num_theta=SPEC.num_values)
PRIMITIVES = load_primitives_config().primitives


def make_net(cfg: NetConfig = NET, seed: int = 0) -> QdpNet:
    torch.manual_seed(seed)
    return QdpNet(cfg).eval()


@pytest.fixture
def ckpt(tmp_path: Path) -> Path:
    return save_checkpoint(tmp_path / "policy.pt", net_state=make_net().state_dict(), net_config=NET, action=SPEC,
                           counters={"env_steps": 12, "updates": 3})


@torch.no_grad()
def q_maps(net: QdpNet, seed: int = 5) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    s = torch.rand(2, 1, D_PX, D_PX, generator=gen)
    picked = net.pick(s)
    w, q2 = net.place(s, picked, crop_at(s, torch.tensor([[10, 20], [40, 33]]), net.cfg.crop_px))
    return picked.q_pick, q2, net.theta(s, picked, w, q2)


# --- round trip --------------------------------------------------------------------------------------------
def test_round_trip_gives_identical_q_maps(ckpt: Path) -> None:
    payload = load_checkpoint(ckpt)
    assert payload["net_config"] == NET and payload["action"] == SPEC
    assert payload["counters"] == {"env_steps": 12, "updates": 3}
    runner = PolicyRunner.from_checkpoint(ckpt, device="cpu")
    assert runner.source == ckpt and runner.counters["env_steps"] == 12 and runner.spec == SPEC
    for a, b in zip(q_maps(make_net()), q_maps(runner.policy.net)):
        assert torch.equal(a, b)
    assert not list(ckpt.parent.glob(".*tmp*")), "no temporary file is left behind"


def test_resumed_learner_continues_exactly(tmp_path: Path) -> None:
    """Networks, target and optimiser all come back: one more update gives the same weights either way."""
    rng = np.random.default_rng(0)
    masks = np.zeros((2, D_PX, D_PX), bool)
    masks[:, 20:40, 20:40] = True
    batch = Batch(rng.random((2, D_PX, D_PX), dtype=np.float32), np.array([[22, 25], [30, 31]]),
                  np.array([[5, 6], [50, 40]]), np.array([1, 4]), np.array([0.3, 0.6], np.float32),
                  rng.random((2, D_PX, D_PX), dtype=np.float32), masks, masks, np.zeros(2, np.float32))
    cfg = SdqnConfig(learning_rate=1e-3, target_update_every=1000)
    first = SdqnLearner(NET, cfg, CPU, seed=1)
    first.update(batch)
    first.sync_target()
    first.update(batch)
    path = save_checkpoint(tmp_path / "c.pt", net_state=first.net.state_dict(), net_config=NET, action=SPEC,
                           target_state=first.target.state_dict(), optimizer_state=first.optimizer.state_dict())
    payload = load_checkpoint(path)
    second = SdqnLearner(NET, cfg, CPU, seed=99)
    second.net.load_state_dict(payload["net"])
    second.target.load_state_dict(payload["target"])
    second.optimizer.load_state_dict(payload["optimizer"])
    a, b = first.update(batch), second.update(batch)
    assert a == b
    for x, y in zip(first.net.state_dict().values(), second.net.state_dict().values()):
        assert torch.equal(x, y)


def test_untrained_checkpoint_loads(tmp_path: Path) -> None:
    path = write_untrained_checkpoint(tmp_path / "untrained.pt", net_config=NET)
    runner = PolicyRunner.from_checkpoint(path, device="cpu")
    assert runner.counters == {"env_steps": 0, "updates": 0}
    assert runner.spec.primitive == "pick_and_place" and runner.spec.num_values == 5
    dynamic = load_checkpoint(write_untrained_checkpoint(tmp_path / "dynamic.pt", primitive="dynamic"))
    assert dynamic["action"].primitive == "dynamic"
    assert dynamic["net_config"].num_theta == dynamic["action"].num_values == len(PRIMITIVES.mid_speeds_mps)


# --- errors name the file ----------------------------------------------------------------------------------
def assert_error(path: Path, match: str) -> None:
    with pytest.raises(CheckpointError, match=match) as info:
        PolicyRunner.from_checkpoint(path, device="cpu")
    assert str(path) in str(info.value)


def rewrite(path: Path, **changes: object) -> Path:
    payload = torch.load(path, weights_only=True)
    payload.update(changes)
    torch.save(payload, path)
    return path


def test_missing_file(tmp_path: Path) -> None:
    assert_error(tmp_path / "nope.pt", "does not exist")


def test_truncated_file(ckpt: Path) -> None:
    data = ckpt.read_bytes()
    ckpt.write_bytes(data[: len(data) // 2])
    assert_error(ckpt, "corrupt")


def test_garbage_file(tmp_path: Path) -> None:
    path = tmp_path / "garbage.pt"
    path.write_bytes(b"this is not a torch file")
    assert_error(path, "corrupt")


def test_foreign_torch_files(tmp_path: Path) -> None:
    path = tmp_path / "foreign.pt"
    torch.save({"state_dict": {"w": torch.zeros(3)}}, path)
    assert_error(path, "not a qdp SDQN checkpoint")
    torch.save(torch.zeros(3), path)
    assert_error(path, "not a qdp SDQN checkpoint")


def test_wrong_version(ckpt: Path) -> None:
    assert_error(rewrite(ckpt, version=99), "version 99")


def test_theta_count_mismatch(tmp_path: Path) -> None:
    three = dataclasses.replace(NET, num_theta=3)
    path = save_checkpoint(tmp_path / "k3.pt", net_state=make_net(three).state_dict(), net_config=three, action=SPEC)
    assert_error(path, "theta-net has 3 outputs but the action spec lists 5 values")


def test_weights_that_do_not_fit(tmp_path: Path) -> None:
    wider = dataclasses.replace(NET, channels=(8, 16))
    path = save_checkpoint(tmp_path / "w.pt", net_state=make_net(wider).state_dict(), net_config=NET, action=SPEC)
    assert_error(path, "weights do not fit")


def test_invalid_recorded_config(ckpt: Path) -> None:
    net_config = torch.load(ckpt, weights_only=True)["net_config"]
    assert_error(rewrite(ckpt, net_config={**net_config, "depth": 3}), "recorded config is invalid")
    assert_error(rewrite(ckpt, net_config={**net_config, "stem_stride": 3}), "net.stem_stride = 3")


# --- deciding ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scene() -> tuple:
    return scene_observation(D_PX)


def decision_fields(d: Decision) -> list:
    return [getattr(d, f.name) for f in dataclasses.fields(d)]


def test_decide_is_deterministic_and_acts_on_the_cloth(ckpt: Path, scene: tuple) -> None:
    obs, rgb, depth, camera = scene
    runner = PolicyRunner.from_checkpoint(ckpt, device="cpu")
    first, second = runner.decide(rgb, depth, camera), runner.decide(rgb, depth, camera)
    for a, b in zip(decision_fields(first), decision_fields(second)):
        np.testing.assert_array_equal(a, b)
    assert first.rotation_deg in angles_deg(13)
    assert obs.cloth_mask[first.policy_uv_pick[1], first.policy_uv_pick[0]], "the pick is on the cloth"
    validate(first.goal(), PRIMITIVES, WORKSPACE)
    assert first.primitive == "pick_and_place" and first.lift_height_m == SPEC.values[first.theta_index]
    assert first.q_pick.shape == first.q_place.shape == (D_PX, D_PX) and first.q_theta.shape == (5,)
    # The full-image pixels are those of the chosen points (one policy pixel is 720 / 64 Kinect pixels).
    for uv, point in ((first.pick_uv, first.pick_m), (first.place_uv, first.place_m)):
        assert 0 <= uv[0] < 1280 and 0 <= uv[1] < 720
        seen = camera.pixel_to_plane(np.array(uv, float) + 0.5, float(point[2]))
        np.testing.assert_allclose(seen[:2], point[:2], atol=1.19 / D_PX)


def test_act_is_reproducible_for_a_seed(scene: tuple) -> None:
    obs = scene[0]
    policy = QdpPolicy(make_net(), SPEC, CPU)

    def episode(seed: int) -> list[tuple]:
        rng = np.random.default_rng(seed)
        actions = [policy.act(obs, rng, epsilon=0.5) for _ in range(8)]
        return [(a.random, a.angle_deg, a.pick_uv, a.place_uv, a.theta, tuple(a.pick_m), tuple(a.place_m))
                for a in actions]

    first = episode(4)
    assert first == episode(4)
    assert {a[0] for a in first} == {True, False}, "the seed should give both random and greedy actions"
    assert first != episode(5)


@pytest.mark.parametrize("primitive", ["pick_and_place", "dynamic"])
@pytest.mark.parametrize("side_px", [64, 128])
def test_every_action_passes_the_goal_validator(primitive: str, side_px: int) -> None:
    """Random rotations, rounding and the dynamic minimum distance never produce a goal the executor rejects."""
    obs = scene_observation(side_px)[0]
    spec = ActionSpec.for_primitive(primitive, PRIMITIVES)
    cfg = dataclasses.replace(NET, image_side_px=side_px, num_theta=spec.num_values)
    policy = QdpPolicy(make_net(cfg), spec, CPU, PRIMITIVES.min_dynamic_distance_m)
    rng = np.random.default_rng(1)
    for epsilon in (1.0, 0.0):
        for _ in range(6):
            action = policy.act(obs, rng, epsilon=epsilon)
            assert action.random == (epsilon == 1.0)
            validate(action.goal, PRIMITIVES, WORKSPACE)
            assert obs.workspace_mask[action.pick_uv[1], action.pick_uv[0]]
            assert action.gray_rot.shape == (side_px, side_px)


def test_training_can_start_from_the_shipped_policy_only_checkpoint(tmp_path) -> None:
    """`qdp_train --init-from models/qdp_policy.pt`: both networks get its weights and the counters go on."""
    import torch

    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config()
    shipped = Path(__file__).resolve().parents[1] / "models" / "qdp_policy.pt"
    payload = torch.load(shipped, weights_only=True)
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False, init_from=shipped)
    try:
        for name, tensor in payload["net"].items():
            assert torch.equal(trainer.learner.net.state_dict()[name], tensor)
            assert torch.equal(trainer.learner.target.state_dict()[name], tensor)
        assert trainer.counters.env_steps == payload["counters"]["env_steps"] > 0
        assert len(trainer.buffer) == 0
        # The update schedule starts again: no catch-up of the source run's updates, a new warm-up.
        assert trainer.updates_due() == 0
        trainer.counters.env_steps += cfg.warmup_env_steps + 9
        for i in range(cfg.sdqn.batch_size):
            trainer.buffer.add(transition(i, cfg.net.image_side_px))
        assert trainer.updates_due() == int(10 * cfg.updates_per_env_step)
    finally:
        trainer.close()


DRAG = ("action.primitive=drag", "action.parameter=duration_s", "sdqn.reward=coverage_change")
# A network small enough that building a Trainer takes no time.
SMALL_NET = ["net.image_side_px=64", "net.channels=[4,8]", "net.stem_stride=2", "net.crop_px=8",
             "net.crop_channels=[4]", "net.theta_hidden=16"]


def test_an_mvp_run_can_start_from_a_shipped_mvp_checkpoint_and_the_methods_do_not_mix(tmp_path) -> None:
    """`qdp_train --config config/train_mvp.yaml --init-from models/mvp_drag_delta_t12_1k.pt` (how the MVP drag
    checkpoints were continued): both MVP networks get its weights. A QDP run refuses the MVP
    checkpoint, and an MVP run refuses one whose copies were rotated otherwise, each saying why."""
    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config

    models = Path(__file__).resolve().parents[1] / "models"
    mvp_yaml = Path(__file__).resolve().parents[1] / "config" / "train_mvp.yaml"
    shipped = models / "mvp_drag_delta_t12_1k.pt"
    payload = torch.load(shipped, weights_only=True)
    cfg = load_train_config(mvp_yaml, DRAG + ("mvp.theta_value=15",))
    trainer = Trainer(cfg, tmp_path / "mvp", None, resume=False, init_from=shipped)
    try:
        for name, tensor in payload["net"].items():
            assert torch.equal(trainer.learner.net.state_dict()[name], tensor)
            assert torch.equal(trainer.learner.target.state_dict()[name], tensor)
        assert trainer.counters.env_steps == payload["counters"]["env_steps"] == 1000
        assert len(trainer.buffer) == 0
    finally:
        trainer.close()
    with pytest.raises(CheckpointError, match=r"holds a 'mvp' network, this run trains 'qdp'"):
        Trainer(load_train_config(None, DRAG), tmp_path / "qdp", None, resume=False, init_from=shipped)
    with pytest.raises(CheckpointError, match=r"mvp.rotations = 12, this run's config has 8"):
        Trainer(load_train_config(mvp_yaml, DRAG + ("mvp.rotations=8",)), tmp_path / "rot", None, resume=False,
                init_from=shipped)


def test_a_refused_greedy_place_gives_way_to_the_next_best_valid_one(scene: tuple) -> None:
    """With a goal check, the greedy place the primitives would reject is replaced by the best place the check
    accepts (a deterministic policy would otherwise send the rejected goal again on the unchanged image)."""
    obs = scene[0]
    policy = QdpPolicy(make_net(), SPEC, CPU)
    rng = np.random.default_rng(0)
    greedy = policy.act(obs, rng, rotations=13, correct=True)
    refused = tuple(np.round(greedy.place_m, 6))
    seen: list[tuple] = []

    def check(goal) -> str | None:
        seen.append(tuple(np.round(goal.place_m, 6)))
        return "refused for the test" if seen[-1] == refused else None

    chosen = policy.act(obs, rng, rotations=13, correct=True, check=check)
    assert seen[0] == refused and len(seen) >= 2
    assert tuple(np.round(chosen.place_m, 6)) == seen[-1] != refused
    assert (chosen.pick_uv, chosen.theta, chosen.angle_deg) == (greedy.pick_uv, greedy.theta, greedy.angle_deg)
    q = greedy.q_place
    u, v = chosen.place_uv_rot
    assert q[v, u] > -1e8 and q[v, u] <= q[greedy.place_uv_rot[1], greedy.place_uv_rot[0]]
    everything_refused = policy.act(obs, rng, rotations=13, correct=True, check=lambda goal: "no")
    assert everything_refused.place_uv == greedy.place_uv  # none valid: the original, which the executor refuses


def test_a_move_floor_keeps_the_place_away_from_the_pick(ckpt: Path, scene: tuple) -> None:
    """`min_move_m` (deployment only): the place is the best Q2 at least the floor from the pick; the pick, the
    rotation and theta stay what the policy chose without it."""
    obs = scene[0]
    net = make_net()
    free = QdpPolicy(net, SPEC, CPU).act(obs, np.random.default_rng(0), rotations=13)
    assert np.linalg.norm(free.place_m[:2] - free.pick_m[:2]) < 0.06, "the test needs a short greedy move"
    floor_px = min_place_distance_px(obs.camera, SPEC, PRIMITIVES.min_dynamic_distance_m, 0.1)
    assert min_place_distance_px(obs.camera, SPEC, PRIMITIVES.min_dynamic_distance_m) == 0  # P-n-P: none
    dynamic = ActionSpec.for_primitive("dynamic", PRIMITIVES)
    assert (min_place_distance_px(obs.camera, dynamic, 0.04, 0.1) == floor_px
            > min_place_distance_px(obs.camera, dynamic, 0.04) > 0)  # the larger of the chord and the floor
    floored = QdpPolicy(net, SPEC, CPU, min_move_m=0.1).act(obs, np.random.default_rng(0), rotations=13)
    assert (floored.pick_uv, floored.theta, floored.angle_deg) == (free.pick_uv, free.theta, free.angle_deg)
    du, dv = np.subtract(floored.place_uv_rot, floored.pick_uv_rot)
    assert du * du + dv * dv >= floor_px**2
    assert np.linalg.norm(floored.place_m[:2] - floored.pick_m[:2]) >= 0.1 - 1.2 / D_PX  # a pixel of rounding
    vv, uu = np.mgrid[:D_PX, :D_PX]
    far = (uu - floored.pick_uv_rot[0]) ** 2 + (vv - floored.pick_uv_rot[1]) ** 2 >= floor_px**2
    q_free = free.q_place  # the same Q2 before the floor's mask
    assert q_free[dv + floored.pick_uv_rot[1], du + floored.pick_uv_rot[0]] == q_free[far].max()
    assert PolicyRunner.from_checkpoint(ckpt, device="cpu", min_move_m=0.1).policy.min_move_m == 0.1
    for bad in (-0.01, float("nan"), 0.31, "0.1"):
        with pytest.raises(ValueError, match=r"min_move_m must be a number from 0 to 0.3 m"):
            QdpPolicy(net, SPEC, CPU, min_move_m=bad)


def test_a_place_margin_keeps_the_place_inside_the_workspace_edge(ckpt: Path, scene: tuple) -> None:
    """`place_margin_m` (deployment only): the place is the best Q2 at least the margin inside the workspace's
    edge (the box cut by the reach circle); the pick, the rotation and theta stay what the policy chose."""
    obs = scene[0]
    net = make_net()
    free = QdpPolicy(net, SPEC, CPU).act(obs, np.random.default_rng(0), rotations=13)
    margin = 0.1
    assert WORKSPACE.edge_distance_xy(*free.place_m[:2]) < margin, "the test needs a greedy place near the edge"
    kept = QdpPolicy(net, SPEC, CPU, place_margin_m=margin).act(obs, np.random.default_rng(0), rotations=13)
    assert (kept.pick_uv, kept.theta, kept.angle_deg) == (free.pick_uv, free.theta, free.angle_deg)
    m_per_px = obs.camera.T_world_cam[2, 3] / obs.camera.intrinsics.fx_px
    assert WORKSPACE.edge_distance_xy(*kept.place_m[:2]) >= margin - 1.5 * m_per_px  # a pixel of rounding
    region = place_region(rotate(obs, kept.angle_deg).workspace_mask, obs.camera, margin)
    assert region.sum() < 0.6 * rotate(obs, kept.angle_deg).workspace_mask.sum()
    u, v = kept.place_uv_rot
    assert region[v, u] and free.q_place[v, u] == free.q_place[region].max()  # the same Q2 before the mask
    # a random action keeps the margin too
    for seed in range(5):
        rand = QdpPolicy(net, SPEC, CPU, place_margin_m=margin).act(obs, np.random.default_rng(seed), epsilon=1.0)
        assert rand.random and WORKSPACE.edge_distance_xy(*rand.place_m[:2]) >= margin - 1.5 * m_per_px
    assert place_region(obs.workspace_mask, obs.camera, 0.0) is obs.workspace_mask
    with pytest.raises(ValueError, match=r"place margin of 0.1 m \(\d+ px\) leaves no place"):
        place_region(np.pad(np.ones((4, 4), bool), 30), obs.camera, margin)
    assert PolicyRunner.from_checkpoint(ckpt, device="cpu", place_margin_m=0.05).policy.place_margin_m == 0.05
    for bad in (-0.01, float("nan"), 0.16, "0.1"):
        with pytest.raises(ValueError, match=r"place_margin_m must be a number from 0 to 0.15 m"):
            QdpPolicy(net, SPEC, CPU, place_margin_m=bad)


def test_runner_checks_against_the_primitives(ckpt: Path) -> None:
    from qdp_primitives.core.primitives import PrimitiveGoal, goal_problem

    runner = PolicyRunner.from_checkpoint(ckpt, device="cpu").check_with(PRIMITIVES)
    bad = PrimitiveGoal("dynamic", np.array([0.5, 0.0, 0.0]), np.array([0.9, 0.0, 0.0]), mid_speed_mps=0.2)
    assert runner.check(bad) == goal_problem(bad, PRIMITIVES, runner.workspace) is not None
    ok = PrimitiveGoal("dynamic", np.array([0.45, 0.0, 0.0]), np.array([0.6, 0.0, 0.0]), mid_speed_mps=0.2)
    assert runner.check(ok) is None


def _trainer_transition(side_px: int, before: float, after: float) -> dict:
    """A worker's transition message as Trainer.add receives it (images blank; the coverage is what matters)."""
    blank = np.zeros((side_px, side_px), np.uint8)
    return {"gray": blank, "pick_uv": (3, 4), "place_uv": (5, 6), "theta": 1, "reward": after, "next_gray": blank,
            "next_pick_mask": blank.astype(bool), "next_workspace_mask": blank.astype(bool), "done": False,
            "episode_end": False, "random": True, "start_coverage": before,
            "info": {"coverage_before": before, "coverage_after": after, "grasp_success": True}}


@pytest.mark.parametrize(("reward", "expected"), [("coverage", 0.55), ("coverage_change", 0.55 - 0.4)])
def test_trainer_stores_the_configured_reward_and_resume_refuses_another(tmp_path, reward, expected) -> None:
    """sdqn.reward picks what replay stores; resuming with the other reward would mix two kinds: refused."""
    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config(None, [*SMALL_NET, f"sdqn.reward={reward}"])
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False)
    try:
        trainer.add(0, _trainer_transition(64, before=0.4, after=0.55))
        assert trainer.buffer.gather(np.array([0])).reward[0] == pytest.approx(expected)
        trainer.save()
    finally:
        trainer.close()
    other = "coverage" if reward == "coverage_change" else "coverage_change"
    with pytest.raises(CheckpointError, match=f"holds '{reward}' rewards, the config asks for '{other}'"):
        Trainer(load_train_config(None, [*SMALL_NET, f"sdqn.reward={other}"]), tmp_path / "run", None, resume=True)


def test_a_bf16_trainer_warns_before_it_trains_and_an_fp32_one_does_not(tmp_path, capsys) -> None:
    """`sdqn.precision=bf16` starts with the warning `precision_warnings` gives (its online result); fp32 is silent."""
    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config

    for precision in ("fp32", "bf16"):
        trainer = Trainer(load_train_config(None, [*SMALL_NET, f"sdqn.precision={precision}"]), tmp_path / precision,
                          None, resume=False)
        trainer.close()
        warned = [line for line in capsys.readouterr().out.splitlines() if line.startswith("[train] warning:")]
        if precision == "fp32":
            assert warned == []
        else:
            assert warned and "sdqn.precision=bf16" in warned[0] and "float32" in warned[0], warned


def test_resume_reads_the_config_the_checkpoint_records(tmp_path: Path) -> None:
    """`qdp_train --resume` without --config continues with the recorded config (sim physics included), --set
    on top; a policy-only export records none and says so."""
    from qdp_common.config import ConfigError
    from qdp_policy.core.learner import Trainer
    from qdp_policy.core.train_config import load_train_config, recorded_train_config

    small = [*SMALL_NET, "sdqn.reward=coverage_change", "sim.grid_per_edge=8", "sim.time_step_s=0.004", "seed=3"]
    cfg = load_train_config(None, small)
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False)
    try:
        trainer.save()
        ckpt = trainer.checkpoint_path
    finally:
        trainer.close()
    assert recorded_train_config(ckpt) == cfg != load_train_config()
    longer = recorded_train_config(ckpt, ["total_env_steps=5000"])
    assert longer == dataclasses.replace(cfg, total_env_steps=5000)
    with pytest.raises(ConfigError, match=r"checkpoint.pt \[train_config\].*sdqn.*after the overrides"):
        recorded_train_config(ckpt, ["sdqn.gamma=2.0"])
    with pytest.raises(CheckpointError, match="records no training config"):
        recorded_train_config(write_untrained_checkpoint(tmp_path / "untrained.pt"))


def test_the_trainer_reports_the_updates_it_did_per_env_step_and_a_shortfall(tmp_path) -> None:
    """`updates_per_env_step` is what the learner owes; with too little CPU it does fewer, and the run says so."""
    from qdp_policy.core.learner import Trainer, update_shortfall
    from qdp_policy.core.train_config import load_train_config

    cfg = load_train_config(overrides=["updates_per_env_step=2", "warmup_env_steps=64"])
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False)
    try:
        assert trainer.update_rate() == 0.0
        trainer.counters.env_steps, trainer.counters.updates = 64 + 199, 88  # 200 steps owe 400 updates
        assert trainer.update_rate() == pytest.approx(0.44)
    finally:
        trainer.close()
    message = update_shortfall(0.44, 2.0, 200)
    assert message is not None and "0.44 updates per env step, under 50% of the 2 asked" in message
    assert update_shortfall(1.0, 2.0, 200) is None  # half is enough
    assert update_shortfall(0.1, 2.0, 99) is None  # too early to tell


@pytest.mark.parametrize("config", [None, "train_mvp.yaml"])
def test_the_trainer_updates_either_method_through_the_one_learner_interface(tmp_path, config) -> None:
    """QDP's SdqnLearner and the MVP baseline's MvpLearner are both a `Learner`: `update(batch) -> metrics` on a
    replay batch, which the trainer samples and logs the same way for either."""
    from qdp_policy.core.learner import Learner, Trainer, replay_side_px
    from qdp_policy.core.train_config import load_train_config

    path = None if config is None else Path(__file__).resolve().parents[1] / "config" / config
    cfg = load_train_config(path, [*SMALL_NET, "sdqn.batch_size=4", "warmup_env_steps=0"])
    trainer = Trainer(cfg, tmp_path / "run", None, resume=False)
    try:
        assert isinstance(trainer.learner, Learner)
        for _ in range(4):
            trainer.add(0, _trainer_transition(replay_side_px(cfg), before=0.4, after=0.55))
        assert trainer.updates_due() == int((4 + 1) * cfg.updates_per_env_step)  # no warm-up: 4 steps past it
        trainer.update()
        assert trainer.counters.updates == trainer.learner.updates == 1
        assert np.isfinite(trainer.last_metrics["loss"])
    finally:
        trainer.close()


def test_the_counters_are_a_record_that_reads_every_checkpoint_and_refuses_a_foreign_key(tmp_path) -> None:
    """A checkpoint records the counters as a dict of every field; one that lacks some (written by a run that had
    no such counter, or a policy-only export) reads them as 0, and a resumed run goes on counting from there."""
    from qdp_policy.core.learner import Counters, Trainer
    from qdp_policy.core.train_config import load_train_config

    counters = Counters(env_steps=7, updates=3, worker_errors=1)
    assert Counters.from_dict(counters.to_dict(), "here") == counters
    shipped = Path(__file__).resolve().parents[1] / "models" / "qdp_policy.pt"
    recorded = load_checkpoint(shipped)["counters"]
    assert set(recorded) < set(Counters().to_dict())
    read = Counters.from_dict(recorded, str(shipped))
    assert (read.env_steps, read.updates, read.resumes, read.dropped_episodes) == (4000, 10577, 1, 0)
    with pytest.raises(CheckpointError, match=r"x.pt: unknown counters \['steps'\]; a training checkpoint counts"):
        Counters.from_dict({"steps": 3}, "x.pt")

    cfg = load_train_config(None, SMALL_NET)
    first = Trainer(cfg, tmp_path / "run", None, resume=False)
    first.close()
    save_checkpoint(first.checkpoint_path, net_state=first.learner.net.state_dict(), net_config=cfg.net,
                    action=first.spec, target_state=first.learner.target.state_dict(),
                    optimizer_state=first.learner.optimizer.state_dict(), train_config=cfg.to_dict(),
                    counters={"env_steps": 12, "updates": 9, "episodes": 1, "failed_episodes": 0, "resumes": 0,
                              "wall_s": 30})
    resumed = Trainer(cfg, tmp_path / "run", None, resume=True)
    try:
        assert resumed.counters == Counters(env_steps=12, updates=9, episodes=1, resumes=1, wall_s=30)
        assert resumed.learner.updates == 9
        resumed.save()
        assert load_checkpoint(resumed.checkpoint_path)["counters"] == resumed.counters.to_dict()
    finally:
        resumed.close()
