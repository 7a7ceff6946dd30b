"""The training's transport: the environment workers as Ray actors, their queued steps, their faults.

`WorkerPool` starts the workers (qdp_policy.tools.actor.EnvWorker, one CPU each, spread over the nodes), keeps
PIPELINE_DEPTH `step` calls queued on each, so a worker never waits for the learner, hands the loop each result
as it arrives (`collect`) and sends the learner's weights to the object store once per version (`publish`); the
workers' next calls carry the reference.

Faults: a worker whose process dies is restarted by Ray (up to MAX_WORKER_RESTARTS times); the interaction it
was playing is lost, its episode is dropped (`dropped_episodes`, `worker_restarts`) and, once Ray has it back,
it is reseeded and starts a new one. A step that raises drops its episode too (`worker_errors`); more than
MAX_WORKER_ERRORS of them stop the run.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from qdp_policy.core.learner import Counters

PIPELINE_DEPTH = 2
"""Calls queued on each worker: one running, one waiting, so the worker goes on while the driver updates."""
MAX_WORKER_ERRORS = 20
"""Exceptions raised by workers' steps (not their deaths) the run tolerates; one more stops it (a bug, not bad
luck)."""
RESULT_WAIT_S = 1800.0
"""Longest wait for any worker's result before the run stops with an error (no worker has made progress)."""
PLACEMENT_WAIT_S = 300.0
"""How long the workers may take to be placed and to build their worlds."""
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
    queued: int = 0
    reviving: object = None
    """The pending `reseed` call of a worker Ray is restarting; no steps go to it until that call succeeds."""
    seed: list = field(default_factory=list)
    revive_at: float = 0.0
    """When to ask again (`reseed` failed: the actor is still restarting)."""
    died_at: float = 0.0


class WorkerPool:
    """`cfg.workers` environment workers on the running Ray instance (see the module docstring).

    `counters`: the run's counters, where the pool counts `worker_restarts` and `worker_errors` (and whose
    `resumes` seeds the workers); `drop_episode(w)`: called when worker `w`'s episode is lost to a fault.
    """

    def __init__(self, cfg, counters: Counters, drop_episode: Callable[[int], None],
                 sim_config_path: Path | None = None, worker_cls: type | None = None) -> None:
        import ray

        from qdp_policy.tools.actor import EnvWorker, remote_env_worker
        from qdp_policy.tools.ray_runtime import RayPlacementError

        self.cfg, self.counters, self._drop_episode = cfg, counters, drop_episode
        self.env_steps_by_node: dict[str, int] = {}
        """Transitions collected per Ray node."""
        self._pending: dict = {}  # future of a step -> (worker index, incarnation)
        self._reviving: dict = {}  # future of a restarting worker's reseed -> worker index
        self._version, self._weights = -1, [None]
        actor_cls = remote_env_worker(worker_cls or EnvWorker)
        cfg_dict, sim_path = cfg.to_dict(), str(sim_config_path) if sim_config_path else None
        self._workers = [_Worker(actor_cls.options(scheduling_strategy="SPREAD").remote(
            w, cfg_dict, sim_path, self._seed(w, 0))) for w in range(cfg.workers)]
        ready, waiting = ray.wait([w.handle.where.remote() for w in self._workers], num_returns=cfg.workers,
                                  timeout=PLACEMENT_WAIT_S)
        if waiting:
            cpus = ray.cluster_resources().get("CPU", 0)
            raise RayPlacementError(f"{len(waiting)} of {cfg.workers} environment workers were not placed in "
                                    f"{PLACEMENT_WAIT_S:.0f} s; the Ray cluster has {cpus:g} CPUs, each worker "
                                    f"needs one")
        for where in ray.get(ready):
            print(f"[train] worker {where['worker']} on node {where['node'][:12]} (pid {where['pid']})", flush=True)
        self._last_result = time.perf_counter()

    def _seed(self, w: int, restarts: int) -> list[int]:
        return [self.cfg.seed, w, self.counters.resumes, restarts]

    def publish(self, weights: dict) -> None:
        """`weights` (a state dict) into the object store, once; the calls dispatched from now on carry them."""
        import ray

        self._version, self._weights = self._version + 1, [ray.put(weights)]

    def dispatch(self, epsilon: float, wanted: int) -> None:
        """Queue `step` calls (acting with `epsilon`) until every live worker has PIPELINE_DEPTH, or `wanted` are in
        flight; ask a restarting worker whether it is back."""
        now = time.perf_counter()
        for w, worker in enumerate(self._workers):
            if worker.died_at and worker.reviving is None and now >= worker.revive_at:
                worker.reviving = worker.handle.reseed.remote(worker.seed)
                self._reviving[worker.reviving] = w
            while (worker.reviving is None and not worker.died_at and worker.queued < PIPELINE_DEPTH
                    and len(self._pending) < wanted):
                call = worker.handle.step.remote(self._weights, self._version, epsilon)
                self._pending[call] = (w, worker.incarnation)
                worker.queued += 1

    def collect(self, wait_s: float) -> list[tuple[int, dict]]:
        """The (worker index, message) of a step that finished within `wait_s` (`EnvWorker.step`'s message), or
        none; a fault or a worker coming back is handled here and gives none."""
        import ray
        from ray.exceptions import RayActorError, RayTaskError

        ready, _ = ray.wait([*self._pending, *self._reviving], num_returns=1, timeout=wait_s)
        if not ready:
            if time.perf_counter() - self._last_result > RESULT_WAIT_S:
                raise RuntimeError(f"no environment worker returned a step in {RESULT_WAIT_S:.0f} s")
            return []
        future = ready[0]
        if future in self._reviving:
            self._revived(self._workers[self._reviving.pop(future)], future)
            return []
        w, incarnation = self._pending.pop(future)
        self._workers[w].queued -= 1
        self._last_result = time.perf_counter()
        try:
            message = ray.get(future)
        except RayActorError as exc:
            if incarnation == self._workers[w].incarnation:
                self._died(w, exc)
            return []  # a call queued behind the one that died: nothing was played
        except RayTaskError as exc:
            self._raised(w, exc)
            return []
        if message["kind"] == "transition":
            steps = 1 + len(message.get("branches", ()))
            self.env_steps_by_node[message["node"]] = self.env_steps_by_node.get(message["node"], 0) + steps
        return [(w, message)]

    def _died(self, w: int, exc: Exception) -> None:
        """Count the death, drop the episode, reseed the restarted actor; stop the run after too many deaths."""
        from tqdm import tqdm

        from qdp_policy.tools.actor import MAX_WORKER_RESTARTS

        worker = self._workers[w]
        worker.incarnation += 1
        worker.restarts += 1
        self.counters.worker_restarts += 1
        self._drop_episode(w)
        if worker.restarts > MAX_WORKER_RESTARTS:
            raise RuntimeError(f"environment worker {w} died {worker.restarts} times; the last: {exc}") from exc
        tqdm.write(f"[train] environment worker {w} died ({type(exc).__name__}); its episode is dropped and Ray "
                   f"restarts it ({worker.restarts}/{MAX_WORKER_RESTARTS})")
        worker.seed, worker.died_at, worker.revive_at = self._seed(w, worker.restarts), time.perf_counter(), 0.0

    def _raised(self, w: int, exc: Exception) -> None:
        """Count the error and drop the episode (the worker starts a new one); stop the run after too many."""
        from tqdm import tqdm

        self.counters.worker_errors += 1
        self._drop_episode(w)
        tqdm.write(f"[train] environment worker {w} failed; it starts a new episode:\n{exc}")
        if self.counters.worker_errors > MAX_WORKER_ERRORS:
            raise RuntimeError(f"environment workers raised {MAX_WORKER_ERRORS + 1} errors; the last:\n{exc}") from exc

    @staticmethod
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
                raise RuntimeError(f"an environment worker did not come back in {REVIVE_WAIT_S:.0f} s: "
                                   f"{exc}") from exc
            worker.revive_at = time.perf_counter() + REVIVE_POLL_S
            return
        except ActorDiedError as exc:
            raise RuntimeError(f"an environment worker died for good (Ray stopped restarting it): {exc}") from exc
        worker.died_at = 0.0

    def close(self) -> None:
        """Stop every worker (no restart)."""
        import ray

        for worker in self._workers:
            ray.kill(worker.handle, no_restart=True)
