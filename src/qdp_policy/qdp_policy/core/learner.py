"""The learner of a training run: the replay buffer, the SDQN (or MVP) updates, the counters, the checkpoints and
TensorBoard. It runs in the training's driver process; the environment workers (qdp_policy.tools.actor) send it
their transitions and it gives them its weights (qdp_policy.tools.loop connects the two).

Every `checkpoint_every_env_steps` the run directory gets `checkpoint.pt` (networks, optimiser, counters, config,
episode history) and `replay.npz`; a run resumed from them continues where the checkpoint left off (the replay
is sampled by a generator seeded afresh from `seed`).
TensorBoard scalars go to `<run-dir>/tb` (loss, epsilon, Q-values, coverage).
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import torch

    from qdp_policy.core.replay import Batch


@runtime_checkable
class Learner(Protocol):
    """What training needs of a learner (QDP's `SdqnLearner`, the MVP baseline's `MvpLearner`): online and target
    networks, their optimiser, and one gradient step on a replay batch."""

    net: torch.nn.Module
    target: torch.nn.Module
    optimizer: torch.optim.Optimizer
    updates: int
    """Updates done; the target network is synced from the online one every `target_update_every` of them."""

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step on `batch`; returns what it measured ("loss" at least) for the log."""

    def sync_target(self) -> None:
        """The target network := the online one."""


def make_learner(cfg, device, sim_config_path: Path | None = None) -> Learner:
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


@dataclass
class Counters:
    """What a run has done, counted from its first start; every checkpoint records it (`to_dict`), and a resumed
    or --init-from run reads it back (`from_dict`)."""

    env_steps: int = 0
    """Transitions stored (primitive executions)."""
    updates: int = 0
    episodes: int = 0
    """Episodes played to their end (each has a history record)."""
    failed_episodes: int = 0
    """Episodes the simulator ended (an exploded cloth, no valid action)."""
    dropped_episodes: int = 0
    """Episodes abandoned when their worker died or raised."""
    worker_restarts: int = 0
    """Deaths of a worker's process (Ray restarted it)."""
    branch_steps: int = 0
    """Of `env_steps`, the branches of episodes' first moves (`theta_branches`)."""
    worker_errors: int = 0
    """Exceptions raised by a worker's step."""
    resumes: int = 0
    wall_s: int = 0
    """Wall time in the training loop, over every start of the run [s]."""
    schedule_env_steps: int = 0
    """The env steps the update schedule (warm-up, then `updates_per_env_step`) counts from: 0, or the step an
    --init-from run started at."""
    schedule_updates: int = 0
    """The updates done when the update schedule started."""

    def to_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, where: str) -> Counters:
        """The record a checkpoint holds (a counter it lacks is 0); CheckpointError for a key this record does
        not have."""
        from qdp_policy.core.checkpoint import CheckpointError

        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise CheckpointError(f"{where}: unknown counters {unknown}; a training checkpoint counts {sorted(names)}")
        return cls(**{k: int(v) for k, v in data.items()})


class Trainer:
    """The learner's side of a run: replay, learner, counters, episode history, checkpoints and logging."""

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
        self.learner: Learner = make_learner(cfg, self.device, sim_config_path)
        self.buffer = ReplayBuffer(cfg.replay_capacity, replay_side_px(cfg))
        self.rng = np.random.default_rng(cfg.seed)
        self.counters = Counters()
        self.history: list[dict[str, float]] = []
        self._episode_rewards: dict[int, list[float]] = {}
        self._greedy_thetas: deque[int] = deque(maxlen=THETA_WINDOW)
        self._clock: tuple[float, int] | None = None
        run_dir.mkdir(parents=True, exist_ok=True)
        if resume:
            self._resume()
        elif init_from is not None:
            self._init_from(Path(init_from))
        self._writer = SummaryWriter(str(run_dir / "tb"), purge_step=self.counters.env_steps or None)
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
        self.counters = Counters.from_dict(payload["counters"], str(self.checkpoint_path))
        self.counters.resumes += 1
        self.learner.updates = self.counters.updates
        self.history = list(payload.get("history", []))
        replay = self.run_dir / "replay.npz"
        if replay.is_file():
            self.buffer.load(replay)
        print(f"[train] resumed {self.checkpoint_path}: {self.counters.env_steps} env steps, "
              f"{self.counters.updates} updates, replay {len(self.buffer)}", flush=True)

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
        source = Counters.from_dict(payload["counters"], str(path))
        # The update schedule (warm-up, updates per step) starts again here: the replay is empty, and updates the
        # source run owed (its learner fell behind) are not this run's to catch up on a handful of transitions.
        self.counters = Counters(env_steps=source.env_steps, updates=source.updates, episodes=source.episodes,
                                 schedule_env_steps=source.env_steps, schedule_updates=source.updates)
        self.learner.updates = self.counters.updates
        self.history = list(payload.get("history", []))
        print(f"[train] initialised from {path}: {self.counters.env_steps} env steps seen before", flush=True)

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

    # --- acting: what the workers are given --------------------------------------------------------------
    def epsilon(self) -> float:
        """The exploration rate of the workers' next steps (the linear schedule at the current env step)."""
        from qdp_policy.core.sdqn import epsilon_at

        c = self.cfg
        return epsilon_at(self.counters.env_steps, c.epsilon_start, c.epsilon_end, c.epsilon_decay_env_steps)

    def weights(self) -> dict:
        """The online network's state dict on the CPU (what the workers act with)."""
        return {k: v.detach().cpu() for k, v in self.learner.net.state_dict().items()}

    # --- storing: the workers' results -------------------------------------------------------------------
    def start_episode(self, worker_id: int) -> None:
        """`worker_id` starts a new episode (after one that ended, failed or was dropped)."""
        self._episode_rewards[worker_id] = []

    def _store(self, data: dict) -> int:
        """Put one transition in replay (its reward `sdqn.reward` of the coverage before and after) and count it;
        returns the env step it is."""
        from qdp_policy.core.replay import Transition
        from qdp_policy.core.sdqn import step_reward

        info = data["info"]
        reward = step_reward(self.cfg.sdqn.reward, info["coverage_before"], info["coverage_after"])
        self.buffer.add(Transition(data["gray"], tuple(data["pick_uv"]), tuple(data["place_uv"]), data["theta"],
                                   reward, data["next_gray"], data["next_pick_mask"],
                                   data["next_workspace_mask"], data["done"]))
        self.counters.env_steps += 1
        return self.counters.env_steps

    def add_branch(self, data: dict) -> None:
        """Store a branch of an episode's first move (`theta_branches`): a transition of its own, outside the
        episode's rewards and the greedy theta statistics."""
        self._store(data)
        self.counters.branch_steps += 1
        self._writer.add_scalar("env/branch_coverage_delta",
                                data["info"]["coverage_after"] - data["info"]["coverage_before"],
                                self.counters.env_steps)

    def add(self, worker_id: int, data: dict) -> dict[str, float] | None:
        """Store one transition of `worker_id`'s episode and log it; returns the episode's history record when
        the transition ended it, else None."""
        info = data["info"]
        step = self._store(data)
        self._writer.add_scalar("env/coverage_after", data["reward"], step)
        self._writer.add_scalar("env/coverage_delta", info["coverage_after"] - info["coverage_before"], step)
        self._writer.add_scalar("env/grasp_success", float(info["grasp_success"]), step)
        self._writer.add_scalar("env/epsilon", self.epsilon(), step)
        if not (data["random"] or data.get("theta_random", False)):
            self._greedy_thetas.append(int(data["theta"]))
        rewards = self._episode_rewards.setdefault(worker_id, [])
        rewards.append(data["reward"])
        if not data["episode_end"]:
            return None
        self.counters.episodes += 1
        record = {"env_steps": step, "start": data["start_coverage"], "final": rewards[-1], "max": max(rewards),
                  "epsilon": self.epsilon(), "theta_entropy_bits": theta_entropy_bits(self._greedy_thetas)}
        self.history.append(record)
        self._writer.add_scalar("episode/theta_entropy_bits", record["theta_entropy_bits"], step)
        self._writer.add_scalar("episode/final_coverage", record["final"], step)
        self._writer.add_scalar("episode/max_coverage", record["max"], step)
        self._writer.add_scalar("episode/improvement", record["max"] - record["start"], step)
        self._writer.add_scalar("train/updates_per_env_step", self.update_rate(), step)
        self._episode_rewards[worker_id] = []
        return record

    def drop_episode(self, worker_id: int) -> None:
        """The episode `worker_id` was playing is abandoned (its worker died or raised mid-episode): it gets no
        history record and is counted in `dropped_episodes`. The transitions it had delivered stay in replay, each
        a complete (s, a, r, s') sample."""
        self.counters.dropped_episodes += 1
        self._episode_rewards[worker_id] = []

    def fail_episode(self, worker_id: int) -> None:
        """The episode `worker_id` was playing failed in the simulator (an exploded cloth, no valid action): it is
        counted in `failed_episodes` and the worker starts a new one."""
        self.counters.failed_episodes += 1
        self._episode_rewards[worker_id] = []

    # --- updating ----------------------------------------------------------------------------------------
    def update(self) -> None:
        """One update of the learner on a batch sampled from replay; its metrics are logged every 10th."""
        batch = self.buffer.sample(self.cfg.sdqn.batch_size, self.rng)
        self.last_metrics = self.learner.update(batch)
        self.counters.updates = self.learner.updates
        if self.counters.updates % 10 == 0:
            for key, value in self.last_metrics.items():
                self._writer.add_scalar(f"train/{key}", value, self.counters.env_steps)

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
        return self.counters.env_steps - self.counters.schedule_env_steps - self.cfg.warmup_env_steps

    def _scheduled_updates(self) -> int:
        return self.counters.updates - self.counters.schedule_updates

    def update_rate(self) -> float:
        """Updates done per env step since the warm-up (what `updates_per_env_step` asked for, if the learner kept
        up; it does not when it gets less CPU than the workers leave it)."""
        steps = self.steps_after_warmup() + 1
        return self._scheduled_updates() / steps if steps > 0 else 0.0

    # --- checkpointing -----------------------------------------------------------------------------------
    def start_clock(self) -> None:
        """From now on each `save` records the wall time of this run's loop on top of the earlier runs'."""
        self._clock = (time.perf_counter(), self.counters.wall_s)

    def save(self) -> None:
        """`checkpoint.pt` and `replay.npz` in the run directory (each written atomically)."""
        from qdp_policy.core.checkpoint import save_checkpoint

        if self._clock is not None:
            started, before = self._clock
            self.counters.wall_s = int(before + time.perf_counter() - started)
        learner = self.learner
        save_checkpoint(self.checkpoint_path, net_state=learner.net.state_dict(), net_config=self.cfg.net,
                        action=self.spec, target_state=learner.target.state_dict(),
                        optimizer_state=learner.optimizer.state_dict(), counters=self.counters.to_dict(),
                        train_config=self.cfg.to_dict(), history=self.history)
        self.buffer.save(self.run_dir / "replay.npz")
        self._writer.flush()

    def close(self) -> None:
        """Flush and close the TensorBoard log."""
        self._writer.close()


THETA_WINDOW = 200
"""Greedy moves over which the theta entropy of the training log is taken (the most recent ones)."""


def theta_entropy_bits(thetas) -> float:
    """Entropy [bits] of the theta indices' empirical distribution: 0 when one value is chosen every time,
    log2(K) when K values are chosen equally often; NaN for none."""
    values = np.asarray(list(thetas), dtype=np.int64)
    if values.size == 0:
        return float("nan")
    p = np.bincount(values) / values.size
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum()) + 0.0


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
    less CPU than it needs (other jobs on the cores, or a lower priority than its workers) does fewer updates per
    step than asked, and so trains another recipe than its config records.
    """
    if steps_after_warmup < SHORTFALL_MIN_STEPS or rate >= SHORTFALL_FRACTION * asked:
        return None
    return (f"the learner did {rate:.2f} updates per env step, under {SHORTFALL_FRACTION:.0%} of the "
            f"{asked:g} asked (updates_per_env_step): it got too little CPU beside the workers (other load on the "
            f"cores, or a lower priority than theirs). This run is not the recipe its config records; compare "
            f"it by its counters (updates, env_steps), or train again on otherwise idle cores")


