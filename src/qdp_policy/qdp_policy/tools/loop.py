"""The training loop: the learner (qdp_policy.core.learner.Trainer) in this process, fed by environment workers
on Ray (qdp_policy.tools.workers.WorkerPool, the transport).

One pass of the loop is the algorithm: collect a worker's result (waiting only while no update is owed), store
it in replay, queue the workers' next steps, do one of the updates owed (`updates_per_env_step` per collected
step after the warm-up), send the weights out every `weight_sync_every_updates` updates, and checkpoint every
`checkpoint_every_env_steps`. The workers never wait for the learner: each has its next call queued.

A worker that dies or raises loses its episode and plays on (tools/workers.py); a cloth that explodes is
reported by its worker (`failed_episodes`), which carries on with a new cloth. A driver that dies resumes from
its last checkpoint (`qdp_train --resume`).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from qdp_policy.core.learner import Counters

POLL_S = 0.2
"""Wait for a result when no update is owed."""


@dataclass
class LoopResult:
    """What a run did: its checkpoint, its counters and which Ray node collected how many of its transitions."""

    checkpoint: Path
    counters: Counters
    env_steps_by_node: dict[str, int] = field(default_factory=dict)
    ray_mode: str = ""


ResultHook = Callable[[int, dict], None]
"""Called with (worker index, message) for every result the loop takes (tests kill a worker from it)."""


def train(cfg, run_dir: Path, config_path: Path | None = None, resume: bool = False,
          sim_config_path: Path | None = None, init_from: Path | None = None,
          ray_address: str | None = None) -> Path:
    """Run training until `cfg.total_env_steps`; returns the checkpoint path (run_training's, for callers that need
    no more)."""
    return run_training(cfg, run_dir, config_path, resume, sim_config_path, init_from, ray_address).checkpoint


def run_training(cfg, run_dir: Path, config_path: Path | None = None, resume: bool = False,
                 sim_config_path: Path | None = None, init_from: Path | None = None,
                 ray_address: str | None = None, worker_cls: type | None = None,
                 on_result: ResultHook | None = None) -> LoopResult:
    """Run training until `cfg.total_env_steps` on an embedded Ray, or on the cluster at `ray_address` (or
    RAY_ADDRESS); saves the checkpoint at every `checkpoint_every_env_steps` and at the end. `worker_cls`: the
    environment worker's class (default EnvWorker); `on_result`: see ResultHook."""
    from qdp_policy.core.learner import Trainer
    from qdp_policy.tools.ray_runtime import ray_session
    from qdp_policy.tools.workers import WorkerPool

    trainer = Trainer(cfg, run_dir, config_path, resume, sim_config_path, init_from)
    try:
        with ray_session(ray_address, workers=cfg.workers) as mode:
            print(f"[train] Ray: {mode}; {cfg.workers} environment workers", flush=True)
            pool = WorkerPool(cfg, trainer.counters, trainer.drop_episode, sim_config_path, worker_cls)
            _loop(cfg, trainer, pool, on_result)
    finally:
        trainer.close()
    _report(cfg, trainer)
    return LoopResult(trainer.checkpoint_path, trainer.counters, pool.env_steps_by_node, mode)


def _loop(cfg, trainer, pool, on_result: ResultHook | None) -> None:
    """Collect `total_env_steps` transitions while updating; the checkpoint is saved at the end, however it ends."""
    from tqdm import tqdm

    c = trainer.counters
    stop = _StopOnSigterm()
    bar = tqdm(total=cfg.total_env_steps, initial=c.env_steps, unit="step", dynamic_ncols=True, desc="qdp_train",
               mininterval=5.0, file=sys.stdout)
    pool.publish(trainer.weights())
    trainer.start_clock()
    last_checkpoint, updates_since_sync = c.env_steps, 0
    try:
        pool.dispatch(trainer.epsilon(), cfg.total_env_steps - c.env_steps)
        while c.env_steps < cfg.total_env_steps and not stop.requested:
            for w, message in pool.collect(wait_s=0 if trainer.updates_due() > 0 else POLL_S):  # collect
                _store(cfg, trainer, bar, w, message)  # store (and log)
                if on_result is not None:
                    on_result(w, message)
            pool.dispatch(trainer.epsilon(), cfg.total_env_steps - c.env_steps)
            if trainer.updates_due() > 0:  # update
                trainer.update()
                updates_since_sync += 1
                if updates_since_sync >= cfg.weight_sync_every_updates:
                    pool.publish(trainer.weights())
                    updates_since_sync = 0
            if c.env_steps - last_checkpoint >= cfg.checkpoint_every_env_steps:  # checkpoint
                trainer.save()
                last_checkpoint = c.env_steps
    except KeyboardInterrupt:
        tqdm.write("[train] interrupted: saving the checkpoint")
    finally:
        stop.restore()
        bar.close()
        trainer.save()
        pool.close()


def _store(cfg, trainer, bar, w: int, message: dict) -> None:
    """One worker's result into the learner: a transition (and its episode's end), or a failed episode."""
    from tqdm import tqdm

    if message["kind"] == "episode_failed":
        trainer.fail_episode(w)
        tqdm.write(f"[train] worker {w}: episode failed, starting a new one: {message['error']}")
        return
    if message["episode_start"] is not None:
        trainer.start_episode(w)
    for branch in message.get("branches", ()):
        trainer.add_branch(branch)
    episode = trainer.add(w, message["data"])
    bar.update(1 + len(message.get("branches", ())))
    if episode is not None:
        bar.set_postfix(eps=f"{episode['epsilon']:.2f}", cov=f"{episode['start']:.2f}->{episode['final']:.2f}",
                        loss=f"{trainer.last_metrics.get('loss', float('nan')):.3f}",
                        upd=f"{trainer.update_rate():.2f}/{cfg.updates_per_env_step:g}")


class _StopOnSigterm:
    """SIGTERM ends the loop at the end of its pass (the checkpoint is then saved), as Ctrl-C does."""

    def __init__(self) -> None:
        self.requested = False
        self._previous = signal.signal(signal.SIGTERM, self._request)

    def _request(self, *_) -> None:
        self.requested = True

    def restore(self) -> None:
        signal.signal(signal.SIGTERM, self._previous)


def _report(cfg, trainer) -> None:
    from qdp_policy.core.learner import update_shortfall

    c = trainer.counters
    rate = trainer.update_rate()
    branches = f" ({c.branch_steps} of them branches)" if c.branch_steps else ""
    print(f"[train] {c.env_steps} env steps{branches}, {c.updates} updates, {c.episodes} episodes "
          f"({c.failed_episodes} failed, {c.dropped_episodes} dropped, {c.worker_restarts} worker restarts); "
          f"checkpoint {trainer.checkpoint_path}; {c.wall_s / 60:.1f} min in all; {rate:.2f} updates per env step "
          f"after the warm-up ({cfg.updates_per_env_step:g} asked)",
          flush=True)
    shortfall = update_shortfall(rate, cfg.updates_per_env_step, trainer.steps_after_warmup())
    if shortfall:
        print(f"[train] warning: {shortfall}", flush=True)
