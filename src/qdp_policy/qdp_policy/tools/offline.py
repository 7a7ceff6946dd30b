"""Train a QDP network offline, from another run's saved experience: the architecture comparison at equal data.

    qdp_train_offline --from-run runs/qdp_pnp_height --run-dir runs/arch_f2f --set net.architecture=f2f \
                      [--updates N] [--set seed=1] [--export runs/arch_f2f.pt]

Online runs of each architecture see different experience (each explores with its own Q-values), and each
costs about an hour of both cores here. This trains a fresh network of the configured architecture on the
transitions another run collected, in the order it collected them: update k samples only from the first
`warmup + k / updates_per_env_step` transitions, the prefix the online learner had at that update, and the
number of updates defaults to the source run's. Everything else (SDQN loss, target updates, optimiser,
seed) is the training config's. Retraining the source run's own architecture this way gives the reference
row, so the rows of the comparison differ only in the network.

The source run's action spec and image size must match the config (the replay stores theta indices and
128 px images); a wrapped replay buffer (more transitions than its capacity) is refused, as its order is lost.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def prefix_size(update: int, warmup: int, updates_per_env_step: float, available: int) -> int:
    """How many of the source's transitions the online learner had collected at its `update`-th update
    (0-based): Trainer.updates_due allows update k once env_steps >= warmup + k / updates_per_env_step."""
    if updates_per_env_step <= 0:
        return available
    return int(min(available, max(1, warmup + int(np.ceil(update / updates_per_env_step)))))


def train_offline(cfg, source_dir: Path, run_dir: Path, updates: int | None = None, log_every: int = 250) -> Path:
    """Train `cfg.net` on `source_dir`'s replay; writes `run_dir/checkpoint.pt` and returns its path."""
    import torch

    from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    from qdp_policy.core.learner import Counters
    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.core.sdqn import SdqnLearner, choose_device, recorded_reward

    if cfg.method != "qdp":
        raise ValueError(f"offline training is for QDP networks (method qdp), not {cfg.method!r}")
    source_ckpt, source_replay = source_dir / "checkpoint.pt", source_dir / "replay.npz"
    if not source_replay.is_file():
        raise CheckpointError(f"{source_replay} is missing: --from-run needs a training run directory with "
                              f"checkpoint.pt and replay.npz")
    source = load_checkpoint(source_ckpt)
    spec = cfg.action.spec(cfg.primitives())
    if source["action"] != spec:
        raise CheckpointError(f"{source_ckpt} acted with {source['action'].to_dict()}, the config with "
                              f"{spec.to_dict()}: the replay's theta indices would mean other values")
    if source["net_config"].image_side_px != cfg.net.image_side_px:
        raise CheckpointError(f"{source_ckpt}'s images are {source['net_config'].image_side_px} px, the config's "
                              f"{cfg.net.image_side_px} px")
    stored = recorded_reward(source.get("train_config"))
    if stored != cfg.sdqn.reward:
        raise CheckpointError(f"{source_replay}'s rewards are {stored!r}, the config asks for {cfg.sdqn.reward!r} "
                              f"(sdqn.reward): train with the source's reward")
    buffer = ReplayBuffer(max(cfg.replay_capacity, 1), cfg.net.image_side_px)
    buffer.load(source_replay)
    if buffer.total_added > len(buffer):
        raise ValueError(f"{source_replay} has wrapped ({buffer.total_added} transitions added, {len(buffer)} kept): "
                         f"the collection order is lost")
    if len(buffer) < cfg.sdqn.batch_size:
        raise ValueError(f"{source_replay} holds {len(buffer)} transitions, fewer than a batch "
                         f"({cfg.sdqn.batch_size})")
    source_counters = Counters.from_dict(source["counters"], str(source_ckpt))
    total = int(updates if updates is not None else source_counters.updates)
    if total < 1:
        raise ValueError(f"updates = {total} must be >= 1 (the source run records none)")

    torch.set_num_threads(cfg.torch_threads)
    device = choose_device(cfg.device or None)
    learner = SdqnLearner(cfg.net, cfg.sdqn, device, seed=cfg.seed, min_place_distance_px=cfg.min_place_distance_px())
    rng = np.random.default_rng(cfg.seed)
    losses: list[float] = []
    t0 = time.perf_counter()
    for k in range(total):
        n = prefix_size(k, cfg.warmup_env_steps, cfg.updates_per_env_step, len(buffer))
        metrics = learner.update(buffer.gather(rng.integers(0, n, cfg.sdqn.batch_size)))
        losses.append(metrics["loss"])
        if (k + 1) % log_every == 0 or k + 1 == total:
            rate = (k + 1) / (time.perf_counter() - t0)
            print(f"[offline] {cfg.net.architecture}: update {k + 1}/{total} on {n} transitions, mean loss "
                  f"{np.mean(losses[-log_every:]):.3f}, {rate:.1f} updates/s, "
                  f"ETA {(total - k - 1) / rate / 60:.1f} min",
                  flush=True)
    counters = Counters(env_steps=len(buffer), updates=learner.updates, episodes=source_counters.episodes,
                        wall_s=int(time.perf_counter() - t0))
    run_dir.mkdir(parents=True, exist_ok=True)
    path = save_checkpoint(run_dir / "checkpoint.pt", net_state=learner.net.state_dict(), net_config=cfg.net,
                           action=spec, target_state=learner.target.state_dict(),
                           optimizer_state=learner.optimizer.state_dict(), counters=counters.to_dict(),
                           train_config={**cfg.to_dict(), "offline_from": str(source_dir)},
                           history=source.get("history", []))
    print(f"[offline] {total} updates in {(time.perf_counter() - t0) / 60:.1f} min; checkpoint {path}", flush=True)
    return path


def main(argv: list[str] | None = None) -> int:
    # deferred: --help and a bad argument answer without importing torch
    from qdp_common.config import ConfigError
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.core.learner import export_policy
    from qdp_policy.core.train_config import add_override_argument, load_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--from-run", type=Path, required=True,
                        help="training run dir with checkpoint.pt and replay.npz")
    parser.add_argument("--run-dir", type=Path, required=True, help="where this network's checkpoint goes")
    parser.add_argument("--config", type=Path, default=None, help="training YAML (default config/train.yaml)")
    add_override_argument(parser)
    parser.add_argument("--updates", type=int, default=None, help="default: as many as the source run made")
    parser.add_argument("--export", type=Path, default=None, help="also write the policy-only checkpoint here")
    args = parser.parse_args(argv)
    try:
        cfg = load_train_config(args.config, args.overrides)
        ckpt = train_offline(cfg, args.from_run, args.run_dir, args.updates)
        if args.export:
            print(f"[offline] exported {export_policy(ckpt, args.export)}")
    except (ConfigError, CheckpointError, ValueError) as exc:
        print(f"qdp_train_offline: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
