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
Every argument is checked (the source run loaded and matched against the config) before any update; a refusal is
one line naming the argument, exit code 2 (qdp_common.cli).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_common import cli


def prefix_size(update: int, warmup: int, updates_per_env_step: float, available: int) -> int:
    """How many of the source's transitions the online learner had collected at its `update`-th update
    (0-based): Trainer.updates_due allows update k once env_steps >= warmup + k / updates_per_env_step."""
    if updates_per_env_step <= 0:
        return available
    return int(min(available, max(1, warmup + int(np.ceil(update / updates_per_env_step)))))


@dataclass(frozen=True)
class Source:
    """A source run checked for offline training (`check_source`): its checkpoint's payload, replay and counters."""

    checkpoint: dict
    buffer: object
    """The source's ReplayBuffer, in collection order."""
    counters: object
    """The source's Counters."""


def check_source(cfg, source_dir: Path) -> Source:
    """`source_dir`'s checkpoint and replay, checked against `cfg` (the action, image size and reward it trains with;
    an unwrapped replay of at least a batch): CheckpointError or ValueError says what does not fit."""
    from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint
    from qdp_policy.core.learner import Counters
    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.core.sdqn import recorded_reward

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
    return Source(source, buffer, Counters.from_dict(source["counters"], str(source_ckpt)))


def train_offline(cfg, source_dir: Path, run_dir: Path, updates: int | None = None, log_every: int = 250,
                  source: Source | None = None) -> Path:
    """Train `cfg.net` on `source_dir`'s replay (`source`: it checked already); writes `run_dir/checkpoint.pt` and
    returns its path."""
    import torch

    from qdp_policy.core.checkpoint import save_checkpoint
    from qdp_policy.core.learner import Counters
    from qdp_policy.core.sdqn import SdqnLearner, choose_device

    checked = source if source is not None else check_source(cfg, source_dir)
    source, buffer, source_counters = checked.checkpoint, checked.buffer, checked.counters
    spec = cfg.action.spec(cfg.primitives())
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


PROG = "qdp_train_offline"


def _source_run(text: str) -> Path:
    """type= of --from-run: a training run directory holding checkpoint.pt (that loads) and replay.npz."""
    from qdp_policy.core.checkpoint import load_checkpoint

    run = cli.existing_dir(text)
    allowed = "a qdp_train run directory with checkpoint.pt and replay.npz"
    if not (run / "replay.npz").is_file():
        raise cli.Refused(text, allowed, f"{run / 'replay.npz'} is missing")
    try:
        load_checkpoint(run / "checkpoint.pt")
    except ValueError as exc:  # CheckpointError
        raise cli.Refused(text, allowed, cli.one_line(exc)) from exc
    return run


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    # deferred: --help and a bad argument answer without importing torch
    from qdp_common.config import ConfigError
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.core.learner import export_policy
    from qdp_policy.core.train_config import add_override_argument, load_train_config
    from qdp_policy.tools.train import train_config_file

    parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--from-run", required=True,
                        help="training run dir with checkpoint.pt and replay.npz")
    parser.add_argument("--run-dir", type=cli.output_dir, required=True, help="where this network's checkpoint goes")
    parser.add_argument("--config", type=train_config_file, default=None,
                        help="training YAML (default config/train.yaml)")
    add_override_argument(parser)
    parser.add_argument("--updates", type=cli.positive_int, default=None,
                        help="default: as many as the source run made")
    parser.add_argument("--export", type=cli.output_file, default=None,
                        help="also write the policy-only checkpoint here")
    args = parser.parse_args(argv)
    args.from_run = cli.apply("--from-run", _source_run, args.from_run)  # after parsing: the others' form first
    try:
        cfg = load_train_config(args.config, args.overrides)
    except ConfigError as exc:
        if not args.overrides:
            raise cli.RunError(f"the training config does not load: {exc}") from exc
        raise cli.UsageError("--set", " ".join(args.overrides), "KEY=VALUE of existing training-config fields "
                             "(checked like config/train.yaml)", cli.one_line(exc)) from exc
    with cli.refused_as("--from-run", str(args.from_run), "a source run this config can train on (QDP, the same "
                        "action, image size and reward, a replay in its collection order)",
                        (CheckpointError, ValueError)):
        source = check_source(cfg, args.from_run)
    if args.updates is None and source.counters.updates < 1:
        raise cli.UsageError("--updates", "(not given)", "an integer >= 1", "the source run records no updates")
    if cli.check_only():
        return cli.checked(PROG)
    ckpt = train_offline(cfg, args.from_run, args.run_dir, args.updates, source=source)
    if args.export:
        print(f"[offline] exported {export_policy(ckpt, args.export)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
