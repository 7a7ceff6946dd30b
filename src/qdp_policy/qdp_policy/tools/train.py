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

Every argument is checked before any work (`check_training`: the config and --set load strictly, --resume's
checkpoint and --init-from load, --export can be written, the workers fit); a refusal is one line naming the
argument, exit code 2 (qdp_common.cli). The run directory is made once training starts; a new one is removed
again if the run fails before its first checkpoint.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from qdp_common import cli
from qdp_common.config import ConfigError
from qdp_common.dds import ensure_localhost_dds
from qdp_policy.core.learner import export_policy
from qdp_policy.tools.loop import train

PROG = "qdp_train"
CHECKPOINT_FORM = "a qdp_train checkpoint (.pt)"


def train_config_file(text: str) -> Path:
    """type= of --config: a YAML that loads as config/train.yaml does (strictly: an unknown key is refused)."""
    from qdp_policy.core.train_config import load_train_config

    return cli.loadable_file(load_train_config, "a training config YAML (config/train.yaml's form)")(text)


def sim_config_file(text: str) -> Path:
    """type= of --sim-config: a YAML that loads as config/sim.yaml does."""
    from qdp_franka_sim.core.load import load_sim_config  # deferred: pybullet, needed only for --sim-config

    with cli.quiet_native_stderr():  # the sim's loader imports pybullet, which prints its build time
        return cli.loadable_file(load_sim_config, "a sim config YAML (config/sim.yaml's form)")(text)


def checkpoint_file(text: str) -> Path:
    """type= of --init-from: a checkpoint that loads."""
    from qdp_policy.core.checkpoint import load_checkpoint

    return cli.loadable_file(load_checkpoint, CHECKPOINT_FORM)(text)


def ray_address(text: str) -> str:
    if not text.strip():
        raise cli.Refused(text, "HOST:PORT of a running Ray cluster")
    return text


@dataclass(frozen=True)
class Plan:
    """A checked training run (`check_training`): what `run` needs."""

    cfg: object
    run_dir: Path
    config: Path | None
    resume: bool
    sim_config: Path | None
    init_from: Path | None
    ray_address: str | None
    export: Path | None


def _run_config(args):
    """The TrainConfig the run trains with: --resume's recorded one or --config's, the --set overrides and the
    --total-env-steps / --workers flags on top; each refusal names its argument."""
    from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint
    from qdp_policy.core.train_config import load_train_config, recorded_train_config

    checkpoint = args.run_dir / "checkpoint.pt"
    if args.resume:
        with cli.refused_as("--resume", str(args.run_dir), "a --run-dir holding a qdp_train run's checkpoint.pt",
                            (CheckpointError,)):
            if args.config is None:  # continue the run as it was configured, --set on top
                try:
                    return recorded_train_config(checkpoint, args.overrides)
                except ConfigError as exc:
                    if not args.overrides:
                        raise CheckpointError(str(exc)) from exc
                    raise cli.UsageError("--set", " ".join(args.overrides), "KEY=VALUE of existing training-config "
                                         "fields", cli.one_line(exc)) from exc
            load_checkpoint(checkpoint)
    try:
        return load_train_config(args.config, args.overrides)
    except ConfigError as exc:
        if args.config is None and not args.overrides:
            raise cli.RunError(f"the default training config does not load: {exc}") from exc
        if not args.overrides:
            raise cli.UsageError("--config", str(args.config), "a training config YAML", cli.one_line(exc)) from exc
        raise cli.UsageError("--set", " ".join(args.overrides), "KEY=VALUE of existing training-config fields "
                             "(checked like config/train.yaml)", cli.one_line(exc)) from exc


def fit_problem(cfg, payload: dict, resume: bool) -> str | None:
    """Why checkpoint `payload` cannot start (--init-from) or continue (--resume) a run of `cfg`, or None: its
    network, action and method must be the config's, and a resumed replay's reward too (the learner checks the
    same again when it loads the weights)."""
    from qdp_policy.core.sdqn import recorded_reward

    recorded = payload.get("train_config") or {}
    if payload["net_config"] != cfg.net or payload["action"] != cfg.action.spec(cfg.primitives()):
        return "it was trained with another network or action config than this run's"
    if str(recorded.get("method", "qdp")) != cfg.method:
        return f"it holds a {recorded.get('method', 'qdp')!r} network, this run trains {cfg.method!r}"
    if resume and recorded_reward(recorded) != cfg.sdqn.reward:
        return f"its replay holds {recorded_reward(recorded)!r} rewards, the config asks for {cfg.sdqn.reward!r}"
    return None


def _check_fit(cfg, args) -> None:
    from qdp_policy.core.checkpoint import load_checkpoint

    path = args.run_dir / "checkpoint.pt" if args.resume else args.init_from
    if path is None:
        return
    problem = fit_problem(cfg, load_checkpoint(path), args.resume)
    if problem:
        argument, value = ("--resume", args.run_dir) if args.resume else ("--init-from", args.init_from)
        raise cli.UsageError(argument, str(value), "a checkpoint of this run's network, action and method (use the "
                             "config it records, or a new --run-dir)", problem)


def check_training(args) -> Plan:
    """Every argument of a training run checked before any work (no run directory made, no Ray started)."""
    from qdp_policy.tools.ray_runtime import cluster_address

    if args.resume and args.init_from is not None:
        raise cli.UsageError("--init-from", str(args.init_from), "a new run (--init-from) or --resume, not both",
                             "--resume continues the run's own checkpoint")
    cfg = _run_config(args)
    _check_fit(cfg, args)
    flags = (("--total-env-steps", "total_env_steps", args.total_env_steps), ("--workers", "workers", args.workers))
    for argument, name, value in flags:
        if value is not None:
            with cli.refused_as(argument, str(value), f"a value TrainConfig.{name} accepts"):
                cfg = dataclasses.replace(cfg, **{name: value})
    cpus = os.cpu_count() or 1
    if cfg.workers > cpus and not cluster_address(args.ray_address):
        raise cli.UsageError("--workers", str(cfg.workers), f"an integer from 1 to {cpus} (this machine's cores), "
                             "or join a cluster with --ray-address (docs/training_cluster.md)")
    return Plan(cfg, args.run_dir, args.config, args.resume, args.sim_config, args.init_from, args.ray_address,
                args.export)


def run(plan: Plan) -> Path:
    """Train the checked run; the directories this call made for the run are removed again if it fails before its
    first checkpoint (nothing half-written: no run directory holding only a TensorBoard log)."""
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.tools.ray_runtime import RayPlacementError

    made = None if plan.run_dir.exists() else Path(os.path.abspath(plan.run_dir))
    while made is not None and not made.parent.exists():  # the outermost directory the run will make
        made = made.parent
    try:
        ckpt = train(plan.cfg, plan.run_dir, plan.config, plan.resume, plan.sim_config, plan.init_from,
                     plan.ray_address)
    except BaseException as exc:
        if made is not None and not (plan.run_dir / "checkpoint.pt").exists():
            shutil.rmtree(made, ignore_errors=True)
        if isinstance(exc, CheckpointError) and (plan.resume or plan.init_from is not None):
            argument, value = ("--resume", plan.run_dir) if plan.resume else ("--init-from", plan.init_from)
            raise cli.UsageError(argument, str(value), f"{CHECKPOINT_FORM} of this run's network, action and "
                                 "reward", str(exc)) from exc
        if isinstance(exc, RayPlacementError):
            raise cli.UsageError("--workers", str(plan.cfg.workers), "as many workers as Ray has CPUs",
                                 str(exc)) from exc
        raise
    if plan.export:
        print(f"[train] exported {export_policy(ckpt, plan.export)}")
    return ckpt


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    from qdp_policy.core.train_config import MAX_WORKERS, add_override_argument

    ensure_localhost_dds()  # nothing here starts DDS, but a child may import rclpy-using code
    parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--run-dir", type=cli.output_dir, required=True,
                        help="where checkpoints and TensorBoard logs go")
    parser.add_argument("--config", type=train_config_file, default=None,
                        help="training YAML (default config/train.yaml; "
                             "with --resume, the config the checkpoint records)")
    parser.add_argument("--sim-config", type=sim_config_file, default=None, help="sim YAML (default config/sim.yaml)")
    parser.add_argument("--resume", action="store_true", help="continue from <run-dir>/checkpoint.pt")
    add_override_argument(parser)
    parser.add_argument("--total-env-steps", type=cli.positive_int, default=None, help="override total_env_steps")
    parser.add_argument("--workers", type=cli.integer(1, MAX_WORKERS), default=None, help="override workers")
    parser.add_argument("--export", type=cli.output_file, default=None,
                        help="also write the policy-only checkpoint here")
    parser.add_argument("--init-from", type=checkpoint_file, default=None,
                        help="start a new run from a policy-only checkpoint (e.g. models/qdp_policy.pt)")
    parser.add_argument("--ray-address", type=ray_address, default=None,
                        help="join this running Ray cluster (HOST:PORT of `ray start --head`; default RAY_ADDRESS, "
                             "else an embedded Ray on this machine's cores, loopback only)")
    args = parser.parse_args(argv)
    plan = check_training(args)
    if cli.check_only():
        return cli.checked(PROG)
    if args.resume and args.config is None:
        print(f"[train] resuming with the config recorded in {args.run_dir / 'checkpoint.pt'}"
              f"{' and ' + ' '.join(args.overrides) if args.overrides else ''}", flush=True)
    run(plan)
    return 0


if __name__ == "__main__":
    sys.exit(main())
