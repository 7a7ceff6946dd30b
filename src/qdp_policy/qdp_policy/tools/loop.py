"""The training loop: environment workers as Ray actors, the learner in this process, connected through Ray.

Each worker (qdp_policy.tools.actor.EnvWorker, one CPU) plays one interaction per call; the loop keeps
PIPELINE_DEPTH calls queued on every worker, so a worker never waits for the learner, and collects the results
with `ray.wait` over all of them. Between results the learner (qdp_policy.core.learner.Trainer) does the
updates owed (`updates_per_env_step` per collected step after the warm-up); every `weight_sync_every_updates`
updates its weights go to the object store once (`ray.put`) and the workers' next calls carry the reference.

Faults: a worker whose process dies is restarted by Ray (up to MAX_WORKER_RESTARTS times); the interaction it
was playing is lost, its episode is dropped (`dropped_episodes`, `worker_restarts`) and it starts a new one
with a new seed. A cloth that explodes is reported by its worker (`failed_episodes`), which carries on with a
new cloth. A driver that dies resumes from its last checkpoint (`qdp_train --resume`).
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

PIPELINE_DEPTH = 2
"""Calls queued on each worker: one running, one waiting, so the worker goes on while the driver updates."""
MAX_WORKER_ERRORS = 20
"""Exceptions raised by workers' steps (not their deaths) the run tolerates; one more stops it (a bug, not bad
luck)."""
RESULT_WAIT_S = 1800.0
"""Longest wait for any worker's result before the run stops with an error (no worker has made progress)."""
POLL_S = 0.2
"""Wait for a result when no update is owed."""
PLACEMENT_WAIT_S = 300.0
"""How long the workers may take to be placed and to build their worlds."""


@dataclass
class LoopResult:
    """What a run did: its checkpoint, its counters and which Ray node collected how many of its transitions."""

    checkpoint: Path
    counters: dict
    env_steps_by_node: dict[str, int] = field(default_factory=dict)
    ray_mode: str = ""


REVIVE_POLL_S = 0.5
"""How often a restarting worker is asked again whether it is back (Ray refuses calls until it is)."""
REVIVE_WAIT_S = 600.0
"""Longest a worker may take to come back after its process died (its node may be gone for good)."""


@dataclass
class _Worker:
    handle: object
    incarnation: int = 0
    """Bumped at each death: results of calls queued on an earlier incarnation are stale."""
    restarts: int = 0
    reviving: object = None
    """The pending `reseed` call of a worker Ray is restarting; no steps go to it until that call succeeds."""
    seed: list = field(default_factory=list)
    revive_at: float = 0.0
    """When to ask again (`reseed` failed: the actor is still restarting)."""
    died_at: float = 0.0


def _seed(cfg, trainer, w: int, restarts: int) -> list[int]:
    return [cfg.seed, w, trainer.counters["resumes"], restarts]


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

    trainer = Trainer(cfg, run_dir, config_path, resume, sim_config_path, init_from)
    try:
        with ray_session(ray_address, workers=cfg.workers) as mode:
            print(f"[train] Ray: {mode}; {cfg.workers} environment workers", flush=True)
            by_node = _loop(cfg, trainer, sim_config_path, worker_cls, on_result)
    finally:
        trainer.writer.close()
    _report(cfg, trainer)
    return LoopResult(trainer.checkpoint_path, dict(trainer.counters), by_node, mode)


def _start_workers(cfg, trainer, sim_config_path: Path | None, worker_cls: type | None) -> list[_Worker]:
    """The actors, spread over the nodes, once each has built its world (RayPlacementError if they cannot be
    placed in PLACEMENT_WAIT_S: too few CPUs in the cluster)."""
    import ray

    from qdp_policy.tools.actor import EnvWorker, remote_env_worker
    from qdp_policy.tools.ray_runtime import RayPlacementError

    actor_cls = remote_env_worker(worker_cls or EnvWorker)
    cfg_dict, sim_path = cfg.to_dict(), str(sim_config_path) if sim_config_path else None
    workers = [_Worker(actor_cls.options(scheduling_strategy="SPREAD").remote(
        w, cfg_dict, sim_path, _seed(cfg, trainer, w, 0))) for w in range(cfg.workers)]
    ready, waiting = ray.wait([w.handle.where.remote() for w in workers], num_returns=len(workers),
                              timeout=PLACEMENT_WAIT_S)
    if waiting:
        cpus = ray.cluster_resources().get("CPU", 0)
        raise RayPlacementError(f"{len(waiting)} of {cfg.workers} environment workers were not placed in "
                                f"{PLACEMENT_WAIT_S:.0f} s; the Ray cluster has {cpus:g} CPUs, each worker needs one")
    for where in ray.get(ready):
        print(f"[train] worker {where['worker']} on node {where['node'][:12]} (pid {where['pid']})", flush=True)
    return workers


def _loop(cfg, trainer, sim_config_path: Path | None, worker_cls: type | None,
          on_result: ResultHook | None) -> dict[str, int]:
    """Collect `total_env_steps` transitions while updating; returns transitions collected per node."""
    import ray
    from ray.exceptions import RayActorError, RayTaskError
    from tqdm import tqdm

    workers = _start_workers(cfg, trainer, sim_config_path, worker_cls)
    version, weights = 0, [ray.put(trainer.weights()[0])]
    pending: dict = {}  # future -> (worker index, incarnation)
    queued = [0] * len(workers)
    reviving: dict = {}  # future of a restarting worker's reseed -> worker index
    by_node: dict[str, int] = {}

    def dispatch() -> None:
        for w, worker in enumerate(workers):
            if worker.died_at and worker.reviving is None and time.perf_counter() >= worker.revive_at:
                worker.reviving = worker.handle.reseed.remote(worker.seed)
                reviving[worker.reviving] = w
            while (worker.reviving is None and not worker.died_at and queued[w] < PIPELINE_DEPTH
                    and trainer.counters["env_steps"] + len(pending) < cfg.total_env_steps):
                pending[worker.handle.step.remote(weights, version, trainer.epsilon())] = (w, worker.incarnation)
                queued[w] += 1

    interrupted = {"flag": False}
    previous = signal.signal(signal.SIGTERM, lambda *_: interrupted.__setitem__("flag", True))
    bar = tqdm(total=cfg.total_env_steps, initial=trainer.counters["env_steps"], unit="step", dynamic_ncols=True,
               desc="qdp_train", mininterval=5.0, file=sys.stdout)
    start_wall, wall_before = time.perf_counter(), trainer.counters.get("wall_s", 0)
    last_ckpt, updates_since_sync, last_result = trainer.counters["env_steps"], 0, time.perf_counter()
    try:
        dispatch()
        while trainer.counters["env_steps"] < cfg.total_env_steps and not interrupted["flag"]:
            due = trainer.updates_due()
            ready, _ = ray.wait([*pending, *reviving], num_returns=1, timeout=0 if due > 0 else POLL_S)
            for future in ready:
                if future in reviving:
                    _revived(workers[reviving.pop(future)], future)
                    continue
                w, incarnation = pending.pop(future)
                queued[w] -= 1
                last_result = time.perf_counter()
                try:
                    message = ray.get(future)
                except RayActorError as exc:
                    if incarnation == workers[w].incarnation:
                        _worker_died(cfg, trainer, workers[w], w, exc)
                    continue  # a call queued behind the one that died: nothing was played
                except RayTaskError as exc:
                    trainer.counters["worker_errors"] = trainer.counters.get("worker_errors", 0) + 1
                    trainer.drop_episode(w)
                    tqdm.write(f"[train] environment worker {w} failed; it starts a new episode:\n{exc}")
                    if trainer.counters["worker_errors"] > MAX_WORKER_ERRORS:
                        raise RuntimeError(f"environment workers raised {MAX_WORKER_ERRORS + 1} errors; the "
                                           f"last:\n{exc}") from exc
                    continue
                _take(cfg, trainer, bar, w, message, by_node)
                if on_result is not None:
                    on_result(w, message)
            if not ready and time.perf_counter() - last_result > RESULT_WAIT_S:
                raise RuntimeError(f"no environment worker returned a step in {RESULT_WAIT_S:.0f} s")
            dispatch()
            if trainer.updates_due() > 0:
                trainer.update()
                updates_since_sync += 1
                if updates_since_sync >= cfg.weight_sync_every_updates:
                    version, weights = version + 1, [ray.put(trainer.weights()[0])]
                    updates_since_sync = 0
            if trainer.counters["env_steps"] - last_ckpt >= cfg.checkpoint_every_env_steps:
                trainer.counters["wall_s"] = int(wall_before + time.perf_counter() - start_wall)
                trainer.save()
                last_ckpt = trainer.counters["env_steps"]
    except KeyboardInterrupt:
        tqdm.write("[train] interrupted: saving the checkpoint")
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()
        trainer.counters["wall_s"] = int(wall_before + time.perf_counter() - start_wall)
        trainer.save()
        for worker in workers:
            ray.kill(worker.handle, no_restart=True)
    return by_node


def _worker_died(cfg, trainer, worker: _Worker, w: int, exc: Exception) -> None:
    """Count the death, drop the episode, reseed the restarted actor; stop the run after too many deaths."""
    from tqdm import tqdm

    from qdp_policy.tools.actor import MAX_WORKER_RESTARTS

    worker.incarnation += 1
    worker.restarts += 1
    trainer.counters["worker_restarts"] = trainer.counters.get("worker_restarts", 0) + 1
    trainer.drop_episode(w)
    if worker.restarts > MAX_WORKER_RESTARTS:
        raise RuntimeError(f"environment worker {w} died {worker.restarts} times; the last: {exc}") from exc
    tqdm.write(f"[train] environment worker {w} died ({type(exc).__name__}); its episode is dropped and Ray "
               f"restarts it ({worker.restarts}/{MAX_WORKER_RESTARTS})")
    worker.seed, worker.died_at, worker.revive_at = _seed(cfg, trainer, w, worker.restarts), time.perf_counter(), 0.0


def _revived(worker: _Worker, future) -> None:
    """The answer to a restarting worker's `reseed`: back (steps go to it again), or not yet (ask again in
    REVIVE_POLL_S; RuntimeError after REVIVE_WAIT_S or when Ray gave up on it)."""
    import ray
    from ray.exceptions import ActorDiedError, ActorUnavailableError

    worker.reviving = None
    try:
        ray.get(future)
    except ActorUnavailableError as exc:
        if time.perf_counter() - worker.died_at > REVIVE_WAIT_S:
            raise RuntimeError(f"an environment worker did not come back in {REVIVE_WAIT_S:.0f} s: {exc}") from exc
        worker.revive_at = time.perf_counter() + REVIVE_POLL_S
        return
    except ActorDiedError as exc:
        raise RuntimeError(f"an environment worker died for good (Ray stopped restarting it): {exc}") from exc
    worker.died_at = 0.0


def _take(cfg, trainer, bar, w: int, message: dict, by_node: dict[str, int]) -> None:
    """One worker's result into the learner: a transition (and its episode's end), or a failed episode."""
    from tqdm import tqdm

    if message["kind"] == "episode_failed":
        trainer.fail_episode(w)
        tqdm.write(f"[train] worker {w}: episode failed, starting a new one: {message['error']}")
        return
    data = message["data"]
    if message["episode_start"] is not None:
        trainer.episode_rewards[w] = []  # a worker's new episode (after one that ended or was dropped)
    trainer.add(w, data)
    by_node[message["node"]] = by_node.get(message["node"], 0) + 1
    bar.update(1)
    if data["episode_end"] and trainer.history:
        h = trainer.history[-1]
        rate = trainer.update_rate()
        bar.set_postfix(eps=f"{h['epsilon']:.2f}", cov=f"{h['start']:.2f}->{h['final']:.2f}",
                        loss=f"{trainer.last_metrics.get('loss', float('nan')):.3f}",
                        upd=f"{rate:.2f}/{cfg.updates_per_env_step:g}")
        trainer.writer.add_scalar("train/updates_per_env_step", rate, trainer.counters["env_steps"])


def _report(cfg, trainer) -> None:
    from qdp_policy.core.learner import update_shortfall

    c = trainer.counters
    rate = trainer.update_rate()
    print(f"[train] {c['env_steps']} env steps, {c['updates']} updates, {c['episodes']} episodes "
          f"({c['failed_episodes']} failed, {c.get('dropped_episodes', 0)} dropped, "
          f"{c.get('worker_restarts', 0)} worker restarts); checkpoint {trainer.checkpoint_path}; "
          f"{c['wall_s'] / 60:.1f} min in all; {rate:.2f} updates per env step after the warm-up "
          f"({cfg.updates_per_env_step:g} asked)",
          flush=True)
    shortfall = update_shortfall(rate, cfg.updates_per_env_step, trainer.steps_after_warmup())
    if shortfall:
        print(f"[train] warning: {shortfall}", flush=True)

