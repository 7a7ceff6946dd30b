"""An environment worker: its own PyBullet world, acting epsilon-greedily with the weights it was last given.

`EnvWorker` is a plain class (tests and benches construct it directly); `remote_env_worker()` makes it a Ray actor
with one CPU, restarted when its process dies, whose calls in flight are not retried (the loop drops the episode
they belonged to and counts it). Each `step` call plays one interaction, starting a new episode (a freshly
crumpled cloth) when the last one ended or failed, and returns what replay stores of it.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

MAX_WORKER_RESTARTS = 10
"""Deaths of one worker's process (SIGKILL, a node gone) the run survives; one more stops it."""


def transition_images(cfg, action, next_obs) -> dict:
    """What replay stores of an action and its next observation (QDP: the net's rotated input; MVP: its warped
    64 px copies)."""
    if cfg.method == "mvp":
        from qdp_policy.core.mvp import downsample

        gray, pick_mask, ws_mask = downsample(next_obs, cfg.mvp.image_side_px)
        return {"gray": action.warped_gray, "pick_uv": action.pick_uv_warped, "place_uv": (0, 0),
                "theta": action.transform, "next_gray": gray, "next_pick_mask": pick_mask,
                "next_workspace_mask": ws_mask}
    return {"gray": action.gray_rot, "pick_uv": action.pick_uv_rot, "place_uv": action.place_uv_rot,
            "theta": action.theta, "next_gray": next_obs.gray, "next_pick_mask": next_obs.pick_mask(),
            "next_workspace_mask": next_obs.workspace_mask}


class EnvWorker:
    """One ClothEnv and a CPU copy of the policy network (torch on one thread)."""

    def __init__(self, worker_id: int, cfg_dict: dict, sim_config_path: str | None, seed_seq: list[int]) -> None:
        # deferred: imported in the actor's own process once Ray has placed it (torch and the sim are heavy)
        import torch

        from qdp_common.config import dataclass_from_dict
        from qdp_policy.core.env import ClothEnv
        from qdp_policy.core.nets import QdpNet
        from qdp_policy.core.policy import QdpPolicy
        from qdp_policy.core.train_config import TrainConfig

        cfg = dataclass_from_dict(TrainConfig, cfg_dict, "train config")
        torch.set_num_threads(cfg.torch_threads)
        self.cfg, self.worker_id = cfg, worker_id
        self.rng = np.random.default_rng(np.random.SeedSequence(seed_seq))
        spec = cfg.action.spec(cfg.primitives())
        if cfg.method == "mvp":
            from qdp_policy.core.mvp import MvpNet, MvpPolicy, theta_index

            self.net = MvpNet(cfg.mvp)
            self.policy = MvpPolicy(self.net, cfg.mvp, spec, theta_index(spec, cfg.mvp.theta_value),
                                    torch.device("cpu"))
        else:
            self.net = QdpNet(cfg.net)
            self.policy = QdpPolicy(self.net, spec, torch.device("cpu"), cfg.primitives().min_dynamic_distance_m)
        sim = cfg.sim_config(Path(sim_config_path) if sim_config_path else None)
        self.env = ClothEnv(sim, cfg.primitives(), cfg.net.image_side_px, cfg.episode_steps)
        self.obs = None
        self.weights_version = -1
        self.last_return = time.perf_counter()

    def where(self) -> dict[str, Any]:
        """The node and process this worker runs in (what a test kills, what the loop reports per node)."""
        return {"node": _node_id(), "pid": os.getpid(), "worker": self.worker_id}

    def reseed(self, seed_seq: list[int]) -> None:
        """A new random stream and a new episode (after this worker's process was restarted)."""
        self.rng = np.random.default_rng(np.random.SeedSequence(seed_seq))
        self.obs = None

    def load_weights(self, weights: list, version: int) -> None:
        """`weights`: [ObjectRef of a state dict] (in a list, so Ray does not fetch it for every call)."""
        if version == self.weights_version:
            return
        import ray

        state = weights[0] if isinstance(weights[0], dict) else ray.get(weights[0])
        self.net.load_state_dict(state)
        self.weights_version = version

    def step(self, weights: list, version: int, epsilon: float) -> dict[str, Any]:
        """One interaction with the weights given (loaded when `version` is new). Returns a message:
        {"kind": "transition", "data": ..., "episode_start": coverage or None} or
        {"kind": "episode_failed", "error": ...}, both with the worker's "node", "pid", "step_s" (wall time in this
        call) and "idle_s" (time since the previous call returned: the transport and the driver's share)."""
        from qdp_policy.core.env import EpisodeFailed
        from qdp_policy.core.mvp import NoValidAction

        t0 = time.perf_counter()
        meta = {"node": _node_id(), "pid": os.getpid(), "worker": self.worker_id, "idle_s": t0 - self.last_return}
        self.load_weights(weights, version)
        started, branches = None, []
        try:
            rebuild = None
            if self.obs is None or self.env.done:
                start = self.cfg.starts.draw(self.rng)
                before = self.rng.bit_generator.state
                self.obs = self.env.reset(self.rng, start=start)
                started = self.env.start_coverage
                rebuild = (before, start)
            explore = {"theta_epsilon": self.cfg.theta_epsilon} if self.cfg.theta_epsilon > 0.0 else {}
            action = self.policy.act(self.obs, self.rng, epsilon=epsilon, **explore)
            if rebuild is not None and self.cfg.theta_branches > 0.0 and self.rng.random() < self.cfg.theta_branches:
                branches = self._branches(action, *rebuild)
            next_obs, reward, info = self.env.step(action.goal)
        except (EpisodeFailed, NoValidAction) as exc:
            self.obs = None
            return self._reply({**meta, "kind": "episode_failed", "error": str(exc)}, t0)
        except BaseException:
            self.obs = None  # the caller sees the exception; the next call starts a new episode
            raise
        data = {**self._transition(action, next_obs, reward, info), "episode_end": self.env.done,
                "random": action.random, "theta_random": getattr(action, "theta_random", False)}
        self.obs = next_obs
        return self._reply({**meta, "kind": "transition", "data": data, "episode_start": started,
                            "sim_s": info.sim_s + sum(b["info"]["sim_s"] for b in branches),
                            "branches": branches}, t0)

    def _branches(self, action, rng_before: dict, start) -> list[dict]:
        """`theta_branches`: the first move's pick and place with every other theta value, each from the start
        rebuilt from the random state it was first built with (checked bit for bit); returns their transitions
        and leaves the world rebuilt at the start again, the random stream where it was, for the move itself."""
        from qdp_policy.core.parameter_runs import same_start

        first = same_start(self.env.world, None, "branch start")
        after = self.rng.bit_generator.state
        spec = self.policy.spec
        out = []
        for k, theta in enumerate(t for t in range(spec.num_values) if t != action.theta):
            if k > 0:
                self._rebuild(rng_before, start, first)
            goal = spec.goal(action.pick_m, action.place_m, theta)
            next_obs, reward, info = self.env.step(goal)
            branch = dataclasses.replace(action, theta=theta, goal=goal)
            out.append({**self._transition(branch, next_obs, reward, info), "episode_end": False, "branch": True})
        if out:
            self._rebuild(rng_before, start, first)
        self.rng.bit_generator.state = after
        return out

    def _transition(self, action, next_obs, reward: float, info) -> dict[str, Any]:
        """What replay and the learner's log take of one executed action, an episode's move or a branch."""
        return {**transition_images(self.cfg, action, next_obs), "reward": reward,
                "done": False,  # a 10-step limit is a truncation: the next state still has a value
                "info": dataclasses.asdict(info), "start_coverage": self.env.start_coverage}

    def _rebuild(self, rng_before: dict, start, first) -> None:
        from qdp_policy.core.parameter_runs import same_start

        self.rng.bit_generator.state = rng_before
        self.env.reset(self.rng, start=start)
        same_start(self.env.world, first, "branch start")

    def _reply(self, message: dict[str, Any], t0: float) -> dict[str, Any]:
        self.last_return = time.perf_counter()
        message["step_s"] = self.last_return - t0
        return message

    def close(self) -> None:
        self.env.close()


def _node_id() -> str:
    """The Ray node this process runs on ("local" outside Ray)."""
    try:
        import ray

        return ray.get_runtime_context().get_node_id() if ray.is_initialized() else "local"
    except Exception:
        return "local"


def remote_env_worker(worker_cls: type = EnvWorker, max_restarts: int = MAX_WORKER_RESTARTS):
    """`worker_cls` (EnvWorker or a class with its methods) as a Ray actor class: one CPU, restarted up to
    `max_restarts` times, no call retried."""
    import ray

    return ray.remote(num_cpus=1, max_restarts=max_restarts, max_task_retries=0)(worker_cls)
