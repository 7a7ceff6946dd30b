"""Train QDP (the SDQN) in the simulator: environment workers as Ray actors, one learner, resumable.

    qdp_train --run-dir runs/qdp_pnp_height [--config config/train.yaml] [--resume] [--total-env-steps N]
              [--workers N] [--ray-address ADDR]

Each worker (qdp_policy.tools.actor, one CPU) owns a ClothWorld and a copy of the network and plays
epsilon-greedy episodes (random rotation of the observation at each step); its transitions come back to the
learner in this process (qdp_policy.core.learner), which fills the replay buffer, runs `updates_per_env_step`
SDQN updates per collected step (on CUDA when present) and sends its weights out every
`weight_sync_every_updates` updates (qdp_policy.tools.loop, over the transport qdp_policy.tools.workers). By
default Ray runs embedded, on this machine's cores and on loopback only; `--ray-address` (or RAY_ADDRESS) joins
a running cluster, where `--workers` may exceed one machine's cores (docs/training_cluster.md). Each recipe is a
config overlay (config/train_*.yaml). Every `checkpoint_every_env_steps` the run directory gets
`checkpoint.pt` and `replay.npz`; `--resume` continues from them, with the config the checkpoint records (plus
any --set; --config gives another file, which must then agree with it on the network, the action and the
reward). TensorBoard scalars go to `<run-dir>/tb` (loss, epsilon, Q-values, coverage).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from qdp_policy.core.learner import export_policy
from qdp_policy.tools.loop import train


def main(argv: list[str] | None = None) -> int:
    # deferred: --help and a bad argument answer without importing torch or starting DDS settings
    from qdp_common.config import ConfigError
    from qdp_common.dds import ensure_localhost_dds
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.core.train_config import add_override_argument, load_train_config, recorded_train_config
    from qdp_policy.tools.ray_runtime import RayPlacementError

    ensure_localhost_dds()  # nothing here starts DDS, but a child may import rclpy-using code
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run-dir", type=Path, required=True, help="where checkpoints and TensorBoard logs go")
    parser.add_argument("--config", type=Path, default=None,
                        help="training YAML (default config/train.yaml; "
                             "with --resume, the config the checkpoint records)")
    parser.add_argument("--sim-config", type=Path, default=None, help="sim YAML (default config/sim.yaml)")
    parser.add_argument("--resume", action="store_true", help="continue from <run-dir>/checkpoint.pt")
    add_override_argument(parser)
    parser.add_argument("--total-env-steps", type=int, default=None, help="override total_env_steps")
    parser.add_argument("--workers", type=int, default=None, help="override workers")
    parser.add_argument("--export", type=Path, default=None, help="also write the policy-only checkpoint here")
    parser.add_argument("--init-from", type=Path, default=None,
                        help="start a new run from a policy-only checkpoint (e.g. models/qdp_policy.pt)")
    parser.add_argument("--ray-address", default=None,
                        help="join this running Ray cluster (HOST:PORT of `ray start --head`; default RAY_ADDRESS, "
                             "else an embedded Ray on this machine's cores, loopback only)")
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
        ckpt = train(cfg, args.run_dir, args.config, args.resume, args.sim_config, args.init_from,
                     args.ray_address)
        if args.export:
            print(f"[train] exported {export_policy(ckpt, args.export)}")
    except (ConfigError, CheckpointError, RayPlacementError) as exc:
        print(f"qdp_train: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
