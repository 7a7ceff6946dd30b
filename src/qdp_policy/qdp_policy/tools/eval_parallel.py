"""qdp_evaluate's episodes as Ray tasks: the same episodes as one process runs, on this machine's cores or a cluster.

An episode depends on its set, method and cloth only (qdp_policy.core.evaluation), so each is a task of its own,
retried where its worker process dies, and the episodes come back in the jobs' order.
"""

from __future__ import annotations

from qdp_common import cli
from qdp_policy.core.episodes import Episode
from qdp_policy.core.evaluation import EvalSetup, Job, run_jobs

EPISODE_RETRIES = 2
"""Times an episode is run again when its worker process dies (the same episode: it is deterministic)."""
EPISODE_WAIT_S = 3600.0
"""Longest wait for any running episode to finish (an arm episode takes minutes)."""


def _episode_task(setup: EvalSetup, job: Job) -> Episode:
    """One episode in a Ray worker process: `run_jobs` of that job, torch on the worker's one CPU."""
    import torch

    torch.set_num_threads(1)
    return run_jobs(setup, [job])[0]


def run_jobs_in_parallel(setup: EvalSetup, jobs: list[Job], workers: int,
                         ray_address: str | None = None) -> list[Episode]:
    """`run_jobs` with every episode a Ray task (one CPU each, at most `workers` at a time; retried if its
    process dies), on an embedded Ray (loopback only) or the cluster at `ray_address` (or RAY_ADDRESS); the
    episodes in the jobs' order, as `run_jobs` gives them in one process. One worker and no cluster: `run_jobs` in
    this process."""
    from qdp_policy.tools.ray_runtime import cluster_address, ray_session

    if workers < 1:
        raise ValueError(f"workers must be 1 or more, got {workers}")
    workers = min(workers, len(jobs))
    if workers <= 1 and not cluster_address(ray_address):
        return run_jobs(setup, jobs)
    import ray

    results: list[Episode | None] = [None] * len(jobs)
    with ray_session(ray_address, workers=workers):
        task = ray.remote(num_cpus=1, max_retries=EPISODE_RETRIES)(_episode_task)
        setup_ref = ray.put(setup)
        waiting, running = list(enumerate(jobs)), {}
        while waiting or running:
            while waiting and len(running) < workers:
                k, job = waiting.pop(0)
                running[task.remote(setup_ref, job)] = k
            done, _ = ray.wait(list(running), num_returns=1, timeout=EPISODE_WAIT_S)
            if not done:
                raise cli.RunError(f"no evaluation episode finished in {EPISODE_WAIT_S:.0f} s")
            for future in done:
                results[running.pop(future)] = ray.get(future)
    return results  # type: ignore[return-value]
