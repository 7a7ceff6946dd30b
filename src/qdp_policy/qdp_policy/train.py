"""Train QDP (the SDQN) in the simulator: parallel environment workers, one learner, resumable.

    qdp_train --run-dir runs/qdp_pnp_height [--config config/train.yaml] [--resume] [--total-env-steps N]

Workers (processes, one per core) each own a ClothWorld and a copy of the network; they play epsilon-greedy
episodes (random rotation of the observation at each step) and send transitions to the learner, which
fills the replay buffer, runs `updates_per_env_step` SDQN updates per collected step and sends its weights
back every `weight_sync_every_updates` updates. Every `checkpoint_every_env_steps` the run directory gets
`checkpoint.pt` (networks, optimiser, counters, config, episode history) and `replay.npz`; `--resume`
continues from them, with the config the checkpoint records (plus any --set; --config gives another file,
which must then agree with it on the network, the action and the reward). TensorBoard scalars go to `<run-dir>/tb` (loss, epsilon, Q-values, coverage).
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import os
import pickle
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

POLL_S = 0.2
MAX_WORKER_RESTARTS = 10


class Spool:
    """Messages between processes as files: each written to a temporary name and renamed, so a process killed
    at any instant leaves either a whole message or none (a multiprocessing pipe can be left holding half of
    one, which blocks its reader forever)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.seq = 0

    def put(self, name: str, message: Any) -> None:
        self.seq += 1
        final = self.root / f"{name}_{time.time_ns():020d}_{self.seq:08d}.pkl"
        tmp = final.with_suffix(".tmp")
        with tmp.open("wb") as fh:
            pickle.dump(message, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, final)

    def take(self, limit: int = 64) -> list[Any]:
        """Up to `limit` messages, oldest first, removed from the spool."""
        out = []
        for path in sorted(self.root.glob("msg_*.pkl"), key=lambda p: p.name.split("_")[1])[:limit]:
            with path.open("rb") as fh:
                out.append(pickle.load(fh))
            path.unlink()
        return out

    @property
    def stop_file(self) -> Path:
        return self.root / "STOP"

    @property
    def weights_file(self) -> Path:
        return self.root / "weights.pt"


def _worker(worker_id: int, cfg_dict: dict, config_path: str | None, seed_seq: list[int], spool_dir: str) -> None:
    """Environment worker: play episodes until the spool's STOP file appears, sending transitions as files."""
    spool = Spool(Path(spool_dir))
    weights_stamp = -1
    try:
        import torch

        from qdp_common.config import dataclass_from_dict
        from qdp_policy.core.env import ClothEnv, EpisodeFailed
        from qdp_policy.core.mvp import NoValidAction
        from qdp_policy.core.nets import QdpNet
        from qdp_policy.core.policy import QdpPolicy
        from qdp_policy.core.train_config import TrainConfig

        cfg = dataclass_from_dict(TrainConfig, cfg_dict, "train config")
        torch.set_num_threads(cfg.torch_threads)
        rng = np.random.default_rng(np.random.SeedSequence(seed_seq))
        spec = cfg.action.spec(cfg.primitives())
        if cfg.method == "mvp":
            from qdp_policy.core.mvp import MvpNet, MvpPolicy, theta_index

            net = MvpNet(cfg.mvp)
            policy = MvpPolicy(net, cfg.mvp, spec, theta_index(spec, cfg.mvp.theta_value), torch.device("cpu"))
        else:
            net = QdpNet(cfg.net)
            policy = QdpPolicy(net, spec, torch.device("cpu"), cfg.primitives().min_dynamic_distance_m)
        epsilon = cfg.epsilon_start
        with ClothEnv(cfg.sim_config(Path(config_path) if config_path else None), cfg.primitives(),
                      cfg.net.image_side_px, cfg.episode_steps) as env:
            obs = None
            while not spool.stop_file.exists():
                try:
                    stamp = spool.weights_file.stat().st_mtime_ns
                    if stamp != weights_stamp:
                        state, epsilon = torch.load(spool.weights_file, weights_only=True)
                        net.load_state_dict(state)
                        weights_stamp = stamp
                except (FileNotFoundError, EOFError, RuntimeError):
                    pass  # being replaced right now: keep the current weights
                if obs is None or env.done:
                    obs = env.reset(rng)
                    spool.put("msg", ("episode_start", worker_id, {"coverage": env.start_coverage}))
                try:
                    action = policy.act(obs, rng, epsilon=epsilon)
                    next_obs, reward, info = env.step(action.goal)
                except (EpisodeFailed, NoValidAction) as exc:
                    spool.put("msg", ("episode_failed", worker_id, {"error": str(exc)}))
                    obs = None
                    continue
                spool.put("msg", ("transition", worker_id, {
                    **_transition_images(cfg, action, next_obs), "reward": reward,
                    "done": False,  # a 10-step limit is a truncation: the next state still has a value
                    "episode_end": env.done, "random": action.random, "info": dataclasses.asdict(info),
                    "start_coverage": env.start_coverage,
                }))
                obs = next_obs
    except Exception:  # report, then die: the learner stops the run with this traceback
        spool.put("msg", ("error", worker_id, {"traceback": traceback.format_exc()}))


def _transition_images(cfg, action, next_obs) -> dict:
    """What replay stores of an action and its next observation (QDP: 128 px rotated; MVP: 64 px warped)."""
    if cfg.method == "mvp":
        from qdp_policy.core.mvp import downsample

        gray, pick_mask, ws_mask = downsample(next_obs, cfg.mvp.image_side_px)
        return {"gray": action.warped_gray, "pick_uv": action.pick_uv_warped, "place_uv": (0, 0),
                "theta": action.transform, "next_gray": gray, "next_pick_mask": pick_mask,
                "next_workspace_mask": ws_mask}
    return {"gray": action.gray_rot, "pick_uv": action.pick_uv_rot, "place_uv": action.place_uv_rot,
            "theta": action.theta, "next_gray": next_obs.gray, "next_pick_mask": next_obs.pick_mask(),
            "next_workspace_mask": next_obs.workspace_mask}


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
    """The learner process's state: buffer, SDQN learner, counters, logging."""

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
        self.counters = {"env_steps": 0, "updates": 0, "episodes": 0, "failed_episodes": 0, "resumes": 0,
                         "wall_s": 0}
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
                                  f"{self.cfg.sdqn.reward!r} (sdqn.reward); use a new --run-dir or the reward it records")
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


def train(cfg, run_dir: Path, config_path: Path | None = None, resume: bool = False,
          sim_config_path: Path | None = None, init_from: Path | None = None) -> Path:
    """Run training until `cfg.total_env_steps`; returns the checkpoint path."""
    from tqdm import tqdm

    import torch

    trainer = Trainer(cfg, run_dir, config_path, resume, sim_config_path, init_from)
    ctx = mp.get_context("spawn")
    spool = Spool(run_dir / "spool")
    spool.stop_file.unlink(missing_ok=True)
    for stale in spool.root.glob("msg_*"):
        stale.unlink()  # transitions from a run that was killed: their weights are gone, drop them
    cfg_dict = cfg.to_dict()
    restarts = [0] * cfg.workers

    def start_worker(w: int) -> mp.Process:
        seeds = [cfg.seed, w, trainer.counters["resumes"], restarts[w]]
        p = ctx.Process(target=_worker, args=(w, cfg_dict, str(sim_config_path) if sim_config_path else None,
                                              seeds, str(spool.root)), daemon=True, name=f"qdp-env-{w}")
        p.start()
        return p

    def push_weights() -> None:
        tmp = spool.weights_file.with_suffix(".tmp")
        torch.save(trainer.weights(), tmp)
        os.replace(tmp, spool.weights_file)

    push_weights()
    workers = [start_worker(w) for w in range(cfg.workers)]
    interrupted = {"flag": False}
    previous = signal.signal(signal.SIGTERM, lambda *_: interrupted.__setitem__("flag", True))
    bar = tqdm(total=cfg.total_env_steps, initial=trainer.counters["env_steps"], unit="step", dynamic_ncols=True,
               desc="qdp_train", mininterval=5.0, file=sys.stdout)
    start_wall = time.perf_counter()
    wall_before = trainer.counters.get("wall_s", 0)
    last_ckpt = trainer.counters["env_steps"]
    updates_since_sync = 0
    try:
        while trainer.counters["env_steps"] < cfg.total_env_steps and not interrupted["flag"]:
            messages = spool.take()
            for kind, wid, data in messages:
                if kind == "error":  # the worker exits after this; the supervision below restarts it
                    trainer.counters["worker_errors"] = trainer.counters.get("worker_errors", 0) + 1
                    tqdm.write(f"[train] environment worker {wid} failed:\n{data['traceback']}")
                if kind == "transition":
                    trainer.add(wid, data)
                    bar.update(1)
                    if data["episode_end"] and trainer.history:
                        h = trainer.history[-1]
                        rate = trainer.update_rate()
                        bar.set_postfix(eps=f"{h['epsilon']:.2f}", cov=f"{h['start']:.2f}->{h['final']:.2f}",
                                        loss=f"{trainer.last_metrics.get('loss', float('nan')):.3f}",
                                        upd=f"{rate:.2f}/{cfg.updates_per_env_step:g}")
                        trainer.writer.add_scalar("train/updates_per_env_step", rate, trainer.counters["env_steps"])
                elif kind == "episode_failed":
                    trainer.counters["failed_episodes"] += 1
                    tqdm.write(f"[train] worker {wid}: episode failed, starting a new one: {data['error']}")
            due = trainer.updates_due()
            if due > 0:
                trainer.update()
                updates_since_sync += 1
                if updates_since_sync >= cfg.weight_sync_every_updates:
                    push_weights()
                    updates_since_sync = 0
            elif not messages:
                time.sleep(POLL_S)
            for w, p in enumerate(workers):
                if not p.is_alive():
                    if restarts[w] >= MAX_WORKER_RESTARTS:
                        raise RuntimeError(f"environment worker {p.name} died {restarts[w] + 1} times "
                                           f"(last exit code {p.exitcode})")
                    restarts[w] += 1
                    tqdm.write(f"[train] worker {p.name} died (exit code {p.exitcode}); restarting it "
                               f"({restarts[w]}/{MAX_WORKER_RESTARTS})")
                    workers[w] = start_worker(w)
            if trainer.counters["env_steps"] - last_ckpt >= cfg.checkpoint_every_env_steps:
                trainer.counters["wall_s"] = int(wall_before + time.perf_counter() - start_wall)
                trainer.save()
                last_ckpt = trainer.counters["env_steps"]
    except KeyboardInterrupt:
        tqdm.write("[train] interrupted: saving the checkpoint")
    finally:
        spool.stop_file.touch()
        signal.signal(signal.SIGTERM, previous)
        bar.close()
        trainer.counters["wall_s"] = int(wall_before + time.perf_counter() - start_wall)
        trainer.save()
        for p in workers:
            p.join(timeout=60)  # a worker finishes its current primitive first
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)
        trainer.writer.close()
    hours = (time.perf_counter() - start_wall) / 3600
    rate = trainer.update_rate()
    print(f"[train] {trainer.counters['env_steps']} env steps, {trainer.counters['updates']} updates, "
          f"{trainer.counters['episodes']} episodes ({trainer.counters['failed_episodes']} failed); "
          f"checkpoint {trainer.checkpoint_path}; {hours * 60:.1f} min this run; {rate:.2f} "
          f"updates per env step after the warm-up ({cfg.updates_per_env_step:g} asked)", flush=True)
    shortfall = update_shortfall(rate, cfg.updates_per_env_step, trainer.steps_after_warmup())
    if shortfall:
        print(f"[train] warning: {shortfall}", flush=True)
    return trainer.checkpoint_path


SHORTFALL_FRACTION = 0.5
"""A run whose learner did less than this share of the updates asked gets a warning."""
SHORTFALL_MIN_STEPS = 100
"""... once this many env steps past the warm-up show it (the first updates wait for a batch)."""


def update_shortfall(rate: float, asked: float, steps_after_warmup: int) -> str | None:
    """Why a run's updates fell short of `updates_per_env_step`, or None when they did not (or too early to tell).

    The learner does the updates owed when it gets the CPU; the workers do not wait for it. A learner that gets
    less CPU than it needs (other jobs on the cores, or a lower priority than its workers: a session-13 run whose
    learner was reniced to 10 did 0.44 updates per step of 2 asked) trains another recipe than its config records.
    """
    if steps_after_warmup < SHORTFALL_MIN_STEPS or rate >= SHORTFALL_FRACTION * asked:
        return None
    return (f"the learner did {rate:.2f} updates per env step, under {SHORTFALL_FRACTION:.0%} of the "
            f"{asked:g} asked (updates_per_env_step): it got too little CPU beside the workers (other load on the "
            f"cores, or a lower priority than theirs). This run is not the recipe its config records; compare "
            f"it by its counters (updates, env_steps), or train again on otherwise idle cores")


def main(argv: list[str] | None = None) -> int:
    from qdp_common.config import ConfigError
    from qdp_common.dds import ensure_localhost_dds
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.core.train_config import add_override_argument, load_train_config, recorded_train_config

    ensure_localhost_dds()  # nothing here starts DDS, but a child may import rclpy-using code
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run-dir", type=Path, required=True, help="where checkpoints and TensorBoard logs go")
    parser.add_argument("--config", type=Path, default=None,
                        help="training YAML (default config/train.yaml; with --resume, the config the checkpoint records)")
    parser.add_argument("--sim-config", type=Path, default=None, help="sim YAML (default config/sim.yaml)")
    parser.add_argument("--resume", action="store_true", help="continue from <run-dir>/checkpoint.pt")
    add_override_argument(parser)
    parser.add_argument("--total-env-steps", type=int, default=None, help="override total_env_steps")
    parser.add_argument("--workers", type=int, default=None, help="override workers")
    parser.add_argument("--export", type=Path, default=None, help="also write the policy-only checkpoint here")
    parser.add_argument("--init-from", type=Path, default=None,
                        help="start a new run from a policy-only checkpoint (e.g. models/qdp_policy.pt)")
    args = parser.parse_args(argv)
    try:
        if args.resume and args.config is None:  # continue the run as it was configured, --set on top
            cfg = recorded_train_config(args.run_dir / "checkpoint.pt", args.overrides)
            print(f"[train] resuming with the config recorded in {args.run_dir / 'checkpoint.pt'}"
                  f"{' and ' + ' '.join(args.overrides) if args.overrides else ''}", flush=True)
        else:
            cfg = load_train_config(args.config, args.overrides)
        overrides = {k: v for k, v in (("total_env_steps", args.total_env_steps), ("workers", args.workers))
                     if v is not None}
        cfg = dataclasses.replace(cfg, **overrides)
        ckpt = train(cfg, args.run_dir, args.config, args.resume, args.sim_config, args.init_from)
        if args.export:
            print(f"[train] exported {export_policy(ckpt, args.export)}")
    except (ConfigError, CheckpointError) as exc:
        print(f"qdp_train: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
