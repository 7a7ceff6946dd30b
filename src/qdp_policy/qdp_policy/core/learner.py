"""The learner of a training run: the replay buffer, the SDQN (or MVP) updates, the counters, the checkpoints and
TensorBoard. It runs in the training's driver process; the environment workers (qdp_policy.tools.actor) send it
their transitions and it gives them its weights (qdp_policy.tools.loop connects the two).

Every `checkpoint_every_env_steps` the run directory gets `checkpoint.pt` (networks, optimiser, counters, config,
episode history) and `replay.npz`; a run resumed from them continues exactly where the checkpoint left off.
TensorBoard scalars go to `<run-dir>/tb` (loss, epsilon, Q-values, coverage).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def make_learner(cfg, device, sim_config_path: Path | None = None):
    """The learner `cfg.method` trains: QDP's SdqnLearner or the MVP baseline's MvpLearner, on `device`, seeded by
    `cfg.seed`, with `cfg.sdqn`'s hyper-parameters (MVP trains by the same procedure)."""
    if cfg.method == "mvp":
        from qdp_policy.core.mvp import MvpLearner

        sd = cfg.sdqn
        return MvpLearner(cfg.mvp, sd.gamma, sd.learning_rate, sd.reward_scale, sd.target_update_every, device,
                          seed=cfg.seed, precision=sd.precision)
    from qdp_policy.core.sdqn import SdqnLearner

    return SdqnLearner(cfg.net, cfg.sdqn, device, seed=cfg.seed,
                       min_place_distance_px=cfg.min_place_distance_px(sim_config_path))


def replay_side_px(cfg) -> int:
    """The side of the images replay stores for `cfg.method` (QDP: the net's input; MVP: its warped copies')."""
    return cfg.mvp.image_side_px if cfg.method == "mvp" else cfg.net.image_side_px


class Trainer:
    """The learner's state: buffer, SDQN learner, counters, logging."""

    def __init__(self, cfg, run_dir: Path, config_path: Path | None, resume: bool,
                 sim_config_path: Path | None = None, init_from: Path | None = None) -> None:
        import torch
        from torch.utils.tensorboard import SummaryWriter

        from qdp_policy.core.replay import ReplayBuffer
        from qdp_policy.core.sdqn import choose_device, precision_warnings

        self.cfg, self.run_dir, self.config_path = cfg, run_dir, config_path
        torch.set_num_threads(cfg.torch_threads)
        self.device = choose_device(cfg.device or None)
        for warning in precision_warnings(cfg.sdqn.precision, self.device):
            print(f"[train] warning: {warning}", flush=True)
        self.spec = cfg.action.spec(cfg.primitives())
        self.learner = make_learner(cfg, self.device, sim_config_path)
        self.buffer = ReplayBuffer(cfg.replay_capacity, replay_side_px(cfg))
        self.rng = np.random.default_rng(cfg.seed)
        self.counters = {"env_steps": 0, "updates": 0, "episodes": 0, "failed_episodes": 0,
                         "dropped_episodes": 0, "worker_restarts": 0, "resumes": 0, "wall_s": 0}
        self.history: list[dict[str, float]] = []
        self.episode_rewards: dict[int, list[float]] = {}
        run_dir.mkdir(parents=True, exist_ok=True)
        if resume:
            self._resume()
        elif init_from is not None:
            self._init_from(Path(init_from))
        self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=self.counters["env_steps"] or None)
        self.last_metrics: dict[str, float] = {}

    @property
    def checkpoint_path(self) -> Path:
        return self.run_dir / "checkpoint.pt"

    def _resume(self) -> None:
        from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state
        from qdp_policy.core.sdqn import recorded_reward

        payload = load_checkpoint(self.checkpoint_path, map_location=self.device)
        if payload["net_config"] != self.cfg.net or payload["action"] != self.spec:
            raise CheckpointError(f"{self.checkpoint_path} was trained with another network or action config; "
                                  f"use a new --run-dir or the config it records")
        self._check_method(payload, self.checkpoint_path)
        stored = recorded_reward(payload.get("train_config"))
        if stored != self.cfg.sdqn.reward:
            raise CheckpointError(f"{self.checkpoint_path}'s replay holds {stored!r} rewards, the config asks for "
                                  f"{self.cfg.sdqn.reward!r} (sdqn.reward); "
                                  f"use a new --run-dir or the reward it records")
        load_net_state(self.learner.net, payload["net"], self.checkpoint_path)
        load_net_state(self.learner.target, payload["target"], self.checkpoint_path)
        self.learner.optimizer.load_state_dict(payload["optimizer"])
        self.counters.update(payload["counters"])
        self.counters["resumes"] += 1
        self.learner.updates = self.counters["updates"]
        self.history = list(payload.get("history", []))
        replay = self.run_dir / "replay.npz"
        if replay.is_file():
            self.buffer.load(replay)
        print(f"[train] resumed {self.checkpoint_path}: {self.counters['env_steps']} env steps, "
              f"{self.counters['updates']} updates, replay {len(self.buffer)}", flush=True)

    def _init_from(self, path: Path) -> None:
        """Start from a policy-only checkpoint (the shipped one): its weights in both networks, its step
        counters (so epsilon continues its schedule), a fresh optimiser, an empty replay buffer and the update
        schedule (warm-up, then updates_per_env_step) started afresh."""
        from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state

        payload = load_checkpoint(path, map_location=self.device)
        if payload["net_config"] != self.cfg.net or payload["action"] != self.spec:
            raise CheckpointError(f"{path} was trained with another network or action config than "
                                  f"{self.config_path or 'config/train.yaml'}")
        self._check_method(payload, path)
        load_net_state(self.learner.net, payload["net"], path)
        self.learner.sync_target()
        for key in ("env_steps", "updates", "episodes"):
            self.counters[key] = int(payload["counters"].get(key, 0))
        # The update schedule (warm-up, updates per step) starts again here: the replay is empty, and updates the
        # source run owed (its learner fell behind) are not this run's to catch up on a handful of transitions.
        self.counters["schedule_env_steps"] = self.counters["env_steps"]
        self.counters["schedule_updates"] = self.counters["updates"]
        self.learner.updates = self.counters["updates"]
        self.history = list(payload.get("history", []))
        print(f"[train] initialised from {path}: {self.counters['env_steps']} env steps seen before", flush=True)

    # The MVP fields that give its value map its meaning (the copies' rotations and scales, the place offset, the
    # image); theta_value, max_candidates and target_transforms are run-time choices a continued run may change.
    _MVP_MAP_FIELDS = ("image_side_px", "rotations", "scales", "place_offset_px", "channels")

    def _check_method(self, payload: dict, path: Path) -> None:
        """A checkpoint continues only a run of its own method (QDP's SDQN or the MVP baseline; both record the
        same `net` section) and, for MVP, the same rotated and scaled copies."""
        from qdp_policy.core.checkpoint import CheckpointError

        recorded = payload.get("train_config") or {}
        method = str(recorded.get("method", "qdp"))
        if method != self.cfg.method:
            raise CheckpointError(f"{path} holds a {method!r} network, this run trains {self.cfg.method!r} "
                                  f"(method; MVP runs use --config config/train_mvp.yaml)")
        if method != "mvp":
            return
        mvp = recorded.get("mvp") or {}
        for key in self._MVP_MAP_FIELDS:
            want = getattr(self.cfg.mvp, key)
            have = mvp.get(key, want)
            if (list(have) if isinstance(have, tuple) else have) != (list(want) if isinstance(want, tuple) else want):
                raise CheckpointError(f"{path} was trained with mvp.{key} = {have}, this run's config has {want}; "
                                      f"use the config it records")

    def epsilon(self) -> float:
        from qdp_policy.core.sdqn import epsilon_at

        c = self.cfg
        return epsilon_at(self.counters["env_steps"], c.epsilon_start, c.epsilon_end, c.epsilon_decay_env_steps)

    def weights(self) -> tuple[dict, float]:
        return ({k: v.detach().cpu() for k, v in self.learner.net.state_dict().items()}, self.epsilon())

    def add(self, worker_id: int, data: dict) -> None:
        from qdp_policy.core.replay import Transition
        from qdp_policy.core.sdqn import step_reward

        info = data["info"]
        reward = step_reward(self.cfg.sdqn.reward, info["coverage_before"], info["coverage_after"])
        self.buffer.add(Transition(data["gray"], tuple(data["pick_uv"]), tuple(data["place_uv"]), data["theta"],
                                   reward, data["next_gray"], data["next_pick_mask"],
                                   data["next_workspace_mask"], data["done"]))
        self.counters["env_steps"] += 1
        step = self.counters["env_steps"]
        self.writer.add_scalar("env/coverage_after", data["reward"], step)
        self.writer.add_scalar("env/coverage_delta", info["coverage_after"] - info["coverage_before"], step)
        self.writer.add_scalar("env/grasp_success", float(info["grasp_success"]), step)
        self.writer.add_scalar("env/epsilon", self.epsilon(), step)
        rewards = self.episode_rewards.setdefault(worker_id, [])
        rewards.append(data["reward"])
        if data["episode_end"]:
            self.counters["episodes"] += 1
            record = {"env_steps": step, "start": data["start_coverage"], "final": rewards[-1],
                      "max": max(rewards), "epsilon": self.epsilon()}
            self.history.append(record)
            self.writer.add_scalar("episode/final_coverage", record["final"], step)
            self.writer.add_scalar("episode/max_coverage", record["max"], step)
            self.writer.add_scalar("episode/improvement", record["max"] - record["start"], step)
            self.episode_rewards[worker_id] = []

    def drop_episode(self, worker_id: int) -> None:
        """The episode `worker_id` was playing is abandoned (its worker died mid-episode): it gets no history
        record and is counted in `dropped_episodes`. The transitions it had delivered stay in replay, each a
        complete (s, a, r, s') sample."""
        self.counters["dropped_episodes"] = self.counters.get("dropped_episodes", 0) + 1
        self.episode_rewards[worker_id] = []

    def fail_episode(self, worker_id: int) -> None:
        """The episode `worker_id` was playing failed in the simulator (an exploded cloth, no valid action): it is
        counted in `failed_episodes` and the worker starts a new one."""
        self.counters["failed_episodes"] += 1
        self.episode_rewards[worker_id] = []

    def update(self) -> None:
        batch = self.buffer.sample(self.cfg.sdqn.batch_size, self.rng)
        if self.cfg.method == "mvp":
            self.last_metrics = {"loss": self.learner.update(batch.gray, batch.pick_uv, batch.reward, batch.next_gray,
                                                             batch.next_pick_mask, batch.done)}
        else:
            self.last_metrics = self.learner.update(batch)
        self.counters["updates"] = self.learner.updates
        if self.counters["updates"] % 10 == 0:
            for key, value in self.last_metrics.items():
                self.writer.add_scalar(f"train/{key}", value, self.counters["env_steps"])

    def updates_due(self) -> int:
        """Updates owed now: updates_per_env_step per step after the warm-up, counted from the run's start (or
        from the checkpoint an --init-from run started at)."""
        c = self.cfg
        steps = self.steps_after_warmup()
        if steps < 0 or len(self.buffer) < c.sdqn.batch_size:
            return 0
        return max(0, int((steps + 1) * c.updates_per_env_step) - self._scheduled_updates())

    def steps_after_warmup(self) -> int:
        """Env steps of the update schedule (from the run's start, or the checkpoint an --init-from run started
        at) past the warm-up; negative during it."""
        return self.counters["env_steps"] - self.counters.get("schedule_env_steps", 0) - self.cfg.warmup_env_steps

    def _scheduled_updates(self) -> int:
        return self.counters["updates"] - self.counters.get("schedule_updates", 0)

    def update_rate(self) -> float:
        """Updates done per env step since the warm-up (what `updates_per_env_step` asked for, if the learner kept
        up; it does not when it gets less CPU than the workers leave it)."""
        steps = self.steps_after_warmup() + 1
        return self._scheduled_updates() / steps if steps > 0 else 0.0

    def save(self) -> None:
        from qdp_policy.core.checkpoint import save_checkpoint

        learner = self.learner
        save_checkpoint(self.checkpoint_path, net_state=learner.net.state_dict(), net_config=self.cfg.net,
                        action=self.spec, target_state=learner.target.state_dict(),
                        optimizer_state=learner.optimizer.state_dict(), counters=self.counters,
                        train_config=self.cfg.to_dict(), history=self.history)
        self.buffer.save(self.run_dir / "replay.npz")
        self.writer.flush()


def export_policy(checkpoint: Path, out: Path) -> Path:
    """Copy a training checkpoint without optimiser/target (what ships and what the policy node loads)."""
    from qdp_policy.core.checkpoint import load_checkpoint, save_checkpoint

    payload = load_checkpoint(checkpoint)
    return save_checkpoint(out, net_state=payload["net"], net_config=payload["net_config"], action=payload["action"],
                           counters=payload["counters"], train_config=payload["train_config"],
                           history=payload["history"])


SHORTFALL_FRACTION = 0.5
"""A run whose learner did less than this share of the updates asked gets a warning."""
SHORTFALL_MIN_STEPS = 100
"""... once this many env steps past the warm-up show it (the first updates wait for a batch)."""


def update_shortfall(rate: float, asked: float, steps_after_warmup: int) -> str | None:
    """Why a run's updates fell short of `updates_per_env_step`, or None when they did not (or too early to tell).

    The learner does the updates owed when it gets the CPU; the workers do not wait for it. A learner that gets
    less CPU than it needs (other jobs on the cores, or a lower priority than its workers: a learner reniced to 10
    beside two workers did 0.44 updates per step of 2 asked) trains another recipe than its config records.
    """
    if steps_after_warmup < SHORTFALL_MIN_STEPS or rate >= SHORTFALL_FRACTION * asked:
        return None
    return (f"the learner did {rate:.2f} updates per env step, under {SHORTFALL_FRACTION:.0%} of the "
            f"{asked:g} asked (updates_per_env_step): it got too little CPU beside the workers (other load on the "
            f"cores, or a lower priority than theirs). This run is not the recipe its config records; compare "
            f"it by its counters (updates, env_steps), or train again on otherwise idle cores")


