"""Stand-ins for the training's environment worker: EnvWorker's interface with synthetic transitions (no physics),
so the Ray loop's bookkeeping and fault handling are tested in seconds. Ray ships these classes to its workers by
value (`ship_by_value`): the tests folder is not on their path."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

REWARD_STEP = 0.1
"""The k-th interaction of an episode (k = 1, 2, ...) reports coverage k * REWARD_STEP."""


def ship_by_value() -> None:
    import sys

    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


class FakeWorker:
    """EnvWorker's methods; each `step` is one synthetic interaction of a `episode_steps`-step episode."""

    kill_marker: str | None = None
    """A file path: the worker `kill_worker` SIGKILLs itself at its `kill_at_step`-th step if the file does not
    exist yet (creating it first, so the restarted process plays on)."""
    kill_worker = 1
    kill_at_step = 3
    step_s = 0.0
    """Wall time each step takes (long enough for a restarted worker to be back before the others finish)."""

    def __init__(self, worker_id: int, cfg_dict: dict, sim_config_path: str | None, seed_seq: list[int]) -> None:
        self.worker_id = worker_id
        self.side = int(cfg_dict["net"]["image_side_px"])
        self.episode_steps = int(cfg_dict["episode_steps"])
        self.rng = np.random.default_rng(np.random.SeedSequence(seed_seq))
        self.k = self.episode_steps  # the first call starts an episode
        self.calls = 0
        self.seeds = [list(seed_seq)]

    def where(self) -> dict[str, Any]:
        import ray

        return {"node": ray.get_runtime_context().get_node_id(), "pid": os.getpid(), "worker": self.worker_id}

    def reseed(self, seed_seq: list[int]) -> None:
        self.rng = np.random.default_rng(np.random.SeedSequence(seed_seq))
        self.k = self.episode_steps
        self.seeds.append(list(seed_seq))

    def step(self, weights: list, version: int, epsilon: float) -> dict[str, Any]:
        import ray

        self.calls += 1
        time.sleep(self.step_s)
        if (self.kill_marker and self.worker_id == self.kill_worker and self.calls == self.kill_at_step
                and not Path(self.kill_marker).exists()):
            Path(self.kill_marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        started = None
        if self.k >= self.episode_steps:
            self.k, started = 0, 0.0
        self.k += 1
        d = self.side
        gray = self.rng.random((d, d), dtype=np.float32)
        mask = np.ones((d, d), bool)
        coverage = self.k * REWARD_STEP
        data = {"gray": gray, "pick_uv": (1, 2), "place_uv": (3, 4), "theta": 0, "next_gray": gray,
                "next_pick_mask": mask, "next_workspace_mask": mask, "reward": coverage, "done": False,
                "episode_end": self.k >= self.episode_steps, "random": True,
                "info": {"coverage_before": coverage - REWARD_STEP, "coverage_after": coverage,
                         "grasp_success": True},
                "start_coverage": 0.0}
        return {"kind": "transition", "data": data, "episode_start": started, "sim_s": 0.0, "step_s": 0.0,
                "idle_s": 0.0, "node": ray.get_runtime_context().get_node_id(), "pid": os.getpid(),
                "worker": self.worker_id}

    def close(self) -> None:
        pass
