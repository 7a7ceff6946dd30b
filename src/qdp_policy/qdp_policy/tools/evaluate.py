"""Evaluate policies with the paper's protocol: 10 interactions per episode on seeded held-out cloths.

    qdp_evaluate --methods qdp=models/qdp_policy.pt random fixed=models/qdp_policy.pt:0.5 \
                 --sets normal large --count 10 --out outputs/eval

Each evaluation cloth is crumpled from its own seed (set seed * 1000 + index), so every method starts from the same
cloths; none is a training cloth (training seeds differ; qdp_policy.core.evaluation). Reported per method and set:
the maximum coverage reached within the episode (including the start) and the coverage improvement (max - start),
both over the flat area, mean ± standard error over the cloths (qdp_policy.core.stats). QDP acts greedily on
EVAL_ROTATIONS (13) rotations (0-180 degrees) with the depth correction of the pick; a greedy place whose planned
motion the primitives would reject gives way to the next-best valid one (qdp_policy.core.policy). Writes
`results.md`, `results.csv`, `episodes.csv` (per episode the coverages, thetas, grasps, each interaction's pick
and place xy and the Q3 of each move, for `qdp` and `fixed`, and why the episode ended), `moves.csv` (per
interaction what the executor saw: grasp distance, TCP error at the grasp, release error, tracking error,
aborts; both files' schema is qdp_policy.core.episodes) and `coverage.png` to --out (qdp_policy.tools.eval_outputs).
`--workers N` runs the episodes as Ray tasks, N at a time, on an embedded Ray (this machine's cores, loopback
only) or a cluster (`--ray-address`), with the same results (qdp_policy.tools.eval_parallel).
`--target-coverage C` and `--stop-q T` end an episode as policy_node does (qdp_policy.core.stop): once a move has
brought the coverage to C, or before a move whose Q3 is below T.

Methods (qdp_policy.core.eval_methods):
- `qdp=CKPT`: the SDQN policy;
- `mvp=CKPT`: the MVP baseline (trained with `method: mvp`), parameters fixed at its `mvp.theta_value`;
  `mvp=CKPT:VALUE` runs it with the parameter fixed at VALUE instead (one of the primitive's values; e.g. the
  median of what another QDP policy proposes);
- `fixed=CKPT:VALUE`: the same pick and place, with the learnt parameter forced to VALUE (a fixed-parameter
  policy: how much choosing the parameter matters);
- `random`: uniform pick on the cloth, uniform place in the workspace, uniform parameter value;
- `scripted`: the corner rule of the demo (qdp_franka_sim.core.scripted), with the median parameter.

Every argument is checked before an episode runs (`check_evaluation`: each method's checkpoint loads, a VALUE is
one of the primitive's values, the sets are known, the --set keys exist, --out can be written); a refusal is one
line naming the argument, exit code 2 (qdp_common.cli). The files appear in --out together once every episode
has run, or not at all.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from qdp_common import cli
from qdp_common.config import ConfigError
from qdp_policy.core.actions import MAX_MIN_MOVE_M, MAX_PLACE_MARGIN_M
from qdp_policy.core.eval_methods import VALUED, make_actor, method_label, parse_method
from qdp_policy.core.evaluation import EVAL_SETS, INTERACTIONS, MAX_CLOTHS, EvalSetup, Job, episode_jobs
from qdp_policy.tools.eval_outputs import summarise, write_outputs
from qdp_policy.tools.eval_parallel import run_jobs_in_parallel

PROG = "qdp_evaluate"
METHOD_FORMS = "qdp=CKPT, mvp=CKPT, mvp=CKPT:VALUE, fixed=CKPT:VALUE (VALUE a number), random or scripted"


class Refused(cli.UsageError, ValueError):
    """An argument of the evaluation refused before any episode runs: exit code 2 from the command line, a
    ValueError to a caller of `evaluate`."""


def _refuse(argument: str, value: object, allowed: str, detail: object = "") -> NoReturn:
    raise Refused(argument, value, allowed, cli.one_line(detail))


@dataclass(frozen=True)
class Plan:
    """A checked evaluation (`check_evaluation`): what `run` needs."""

    setup: EvalSetup
    jobs: list[Job]
    workers: int
    ray_address: str | None
    out: Path
    header: str


def _config(setup: EvalSetup):
    """The training config the episodes run with: --train-config, then the --set overrides, each refused by name."""
    from qdp_policy.core.train_config import load_train_config

    try:
        load_train_config(setup.train_config)
    except (ConfigError, OSError) as exc:
        if setup.train_config is None:
            raise cli.RunError(f"the default training config does not load: {exc}") from exc
        _refuse("--train-config", str(setup.train_config), "a training config YAML (config/train.yaml's form)", exc)
    try:
        return setup.config()
    except ConfigError as exc:
        _refuse("--set", " ".join(setup.overrides), "KEY=VALUE of existing training-config fields (checked like "
                "config/train.yaml)", exc)


def _check_methods(methods: list[str], cfg, setup: EvalSetup) -> None:
    """Each method builds its actor (its checkpoint loads, a VALUE is one of the primitive's values) and has a
    name of its own in the files; the value rule has a valued method whose checkpoint supports it."""
    from qdp_policy.core.stop import checkpoint_value_stop_problem

    spec_default = cfg.action.spec(cfg.primitives())
    workspace = cfg.sim_config().workspace
    rule = setup.rule()
    labels: dict[str, str] = {}
    for text in methods:
        _label, kind, path, value = parse_method(text)
        try:
            if path is not None:
                cli.readable_file(path)
            with cli.quiet_native_stderr():  # `scripted` imports pybullet, which prints its build time
                make_actor(kind, path, value, spec_default, workspace, setup.min_move_m, setup.place_margin_m)
        except cli.Refused as exc:
            _refuse("--methods", text, f"{kind}=CKPT with CKPT {exc.allowed}", exc.detail)
        except (ValueError, KeyError, TypeError, RuntimeError, OSError) as exc:  # CheckpointError is a ValueError
            _refuse("--methods", text, "a method whose checkpoint loads (a qdp_train .pt of its kind) and whose "
                    "VALUE is one of the primitive's values", exc)
        label = method_label(text, setup.min_move_m, setup.place_margin_m, rule)
        if label in labels:
            _refuse("--methods", text, "methods with names of their own in the results",
                    f"{labels[label]} is named {label} too")
        labels[label] = text
    if setup.stop_q is not None:
        valued = [parse_method(text) for text in methods if parse_method(text)[1] in VALUED]
        if not valued:
            _refuse("--stop-q", f"{setup.stop_q:g}", "a value rule with a qdp=CKPT or fixed=CKPT:VALUE method",
                    "--stop-q applies to qdp=CKPT and fixed=CKPT:VALUE methods (they have a Q3); none given")
        for _label, _kind, path, _value in valued:
            problem = checkpoint_value_stop_problem(Path(path))
            if problem:
                _refuse("--stop-q", f"{setup.stop_q:g}", "a value rule for a checkpoint trained on the "
                        "coverage-change reward", problem)


def check_evaluation(methods: list[str], sets: list[str], count: int, interactions: int, out: Path,
                     train_config: Path | None = None, first_index: int = 0, overrides: tuple[str, ...] = (),
                     min_move_m: float = 0.0, place_margin_m: float = 0.0, with_arm: bool = False,
                     self_filter: bool = True, workers: int = 1, ray_address: str | None = None,
                     target_coverage: float | None = None, stop_q: float | None = None) -> Plan:
    """Every argument of `evaluate` checked before any episode runs; `Refused` names the first one that is wrong,
    what it was and what is allowed."""
    from qdp_policy.core.stop import StopRule
    from qdp_policy.tools.ray_runtime import cluster_address

    for text in methods or [""]:
        try:
            parse_method(text)
        except ValueError:
            _refuse("--methods", text, f"one of {METHOD_FORMS}")
    if len(set(methods)) < len(methods):
        _refuse("--methods", " ".join(methods), "each method once")
    for cloth_set in sets or [""]:
        if cloth_set not in EVAL_SETS:
            _refuse("--sets", cloth_set, f"one of {', '.join(sorted(EVAL_SETS))}",
                    f"unknown evaluation set {cloth_set!r}")
    if len(set(sets)) < len(sets):
        _refuse("--sets", " ".join(sets), "each set once")
    if not 0 <= first_index < MAX_CLOTHS:
        _refuse("--first-index", first_index, f"an integer from 0 to {MAX_CLOTHS - 1}")
    if not 1 <= count <= MAX_CLOTHS - first_index:
        _refuse("--count", count, f"an integer from 1 to {MAX_CLOTHS - first_index} (cloth indices stay below "
                f"{MAX_CLOTHS})")
    if interactions < 1:
        _refuse("--interactions", interactions, "an integer >= 1")
    for argument, value, largest in (("--min-move-m", min_move_m, MAX_MIN_MOVE_M),
                                     ("--place-margin-m", place_margin_m, MAX_PLACE_MARGIN_M)):
        if not 0.0 <= value <= largest:
            _refuse(argument, value, f"a number from 0 to {largest} m (0 = none)")
    for argument, value, rule in (("--target-coverage", target_coverage, lambda v: StopRule(1, v)),
                                  ("--stop-q", stop_q, lambda v: StopRule(1, None, v))):
        try:
            rule(value)
        except ValueError as exc:
            _refuse(argument, value, "a number the stop rule accepts", exc)
    if not self_filter and not with_arm:
        _refuse("--no-self-filter", "without --with-arm", "it with --with-arm (without the arm there is nothing to "
                "filter out of the images)")
    if workers < 1:
        _refuse("--workers", workers, "an integer >= 1")
    if ray_address == "":
        _refuse("--ray-address", ray_address, "HOST:PORT of a running Ray cluster")
    problem = cli.writable_dir_problem(Path(out))
    if problem:
        _refuse("--out", str(out), "a directory that can be created and written", problem)
    setup = EvalSetup(interactions, train_config, tuple(overrides), min_move_m, place_margin_m, with_arm,
                      self_filter, target_coverage, stop_q)
    cfg = _config(setup)
    _check_methods(methods, cfg, setup)
    jobs = episode_jobs(methods, sets, count, first_index)
    cpus = os.cpu_count() or 1
    if min(workers, len(jobs)) > cpus and not cluster_address(ray_address):
        _refuse("--workers", workers, f"an integer from 1 to {cpus} (this machine's cores), or join a cluster "
                "with --ray-address")
    return Plan(setup, jobs, workers, ray_address, Path(out), _header(setup, cfg, count, first_index))


def _header(setup: EvalSetup, cfg, count: int, first_index: int) -> str:
    """The first line of results.md: the protocol the episodes ran under."""
    from qdp_primitives.core.executor import ARM_TIME_STEP_S  # deferred: brings pinocchio

    physics, rule = cfg.sim_config().physics, setup.rule()
    return (f"Evaluation: {setup.interactions} interactions, {count} cloths per set (seeds {first_index}..."
            f"{first_index + count - 1}), physics grid {physics.grid_per_edge}, dt {physics.time_step_s} s, "
            + (f"the arm (impedance control, physics at {ARM_TIME_STEP_S} s, "
               f"{'arm filtered out of the images' if setup.self_filter else 'arm in view'})" if setup.with_arm
               else "fast gripper")
            + (f"; stop rule: target coverage {rule.target_coverage}" if rule.target_coverage is not None else "")
            + (f"; stop before a move whose Q3 < {rule.q_threshold:g}" if rule.q_threshold is not None else ""))


def run(plan: Plan) -> list[dict]:
    """Run the checked evaluation's episodes and write its files to `plan.out` (together, once all have run)."""
    results = run_jobs_in_parallel(plan.setup, plan.jobs, plan.workers, plan.ray_address)
    rows = summarise(results)
    write_outputs(plan.out, results, rows, plan.header)
    return rows


def evaluate(methods: list[str], sets: list[str], count: int, interactions: int, out: Path,
             train_config: Path | None = None, first_index: int = 0, overrides: tuple[str, ...] = (),
             min_move_m: float = 0.0, place_margin_m: float = 0.0, with_arm: bool = False,
             self_filter: bool = True, workers: int = 1, ray_address: str | None = None,
             target_coverage: float | None = None, stop_q: float | None = None) -> list[dict]:
    """`with_arm`: execute with the Panda under Cartesian impedance control at 1 kHz (ArmExecutor, the physics
    at 1 ms) instead of the fast gripper, on the same starts (crumpled in the arm's world before the arm is
    added, with the fast gripper's physics step), so each cloth pairs with the fast evaluation's. `self_filter`
    (with the arm): the policies see the arm's pixels as bare table (RobotSelfFilter), as in training.
    `workers`: episodes run as Ray tasks, this many at a time (`run_jobs_in_parallel`, on the cluster at
    `ray_address` if given); the results are the same. `target_coverage`, `stop_q`: the stop rule
    (qdp_policy.core.stop): end an episode at this coverage, or before a move whose Q3 is below `stop_q` (a QDP
    policy trained on the coverage-change reward); each episode records why it ended. Every argument is checked
    first (`check_evaluation`, `Refused`, a ValueError)."""
    return run(check_evaluation(methods, sets, count, interactions, out, train_config, first_index, overrides,
                                min_move_m, place_margin_m, with_arm, self_filter, workers, ray_address,
                                target_coverage, stop_q))


def _method(text: str) -> str:
    """type= of one --methods entry: its form (the checkpoint and VALUE are checked by `check_evaluation`)."""
    try:
        parse_method(text)
    except ValueError as exc:
        raise cli.Refused(text, f"one of {METHOD_FORMS}") from exc
    return text


def _train_config_file(text: str) -> Path:
    """type= of --train-config: a YAML that loads as config/train.yaml does (strictly)."""
    from qdp_policy.core.train_config import load_train_config

    return cli.loadable_file(load_train_config, "a training config YAML (config/train.yaml's form)")(text)


def target_coverage_value(text: str) -> float:
    """type= of a --target-coverage: a number the stop rule accepts (qdp_evaluate, qdp_compare)."""
    from qdp_policy.core.stop import StopRule

    value = cli.number()(text)
    try:
        StopRule(1, value)
    except ValueError as exc:
        raise cli.Refused(text, "a coverage the stop rule accepts", str(exc)) from exc
    return value


def _address(text: str) -> str:
    if not text.strip():
        raise cli.Refused(text, "HOST:PORT of a running Ray cluster")
    return text


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    from qdp_policy.core.train_config import add_override_argument

    parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", nargs="+", required=True, type=_method,
                        help="qdp=CKPT | mvp=CKPT[:VALUE] | fixed=CKPT:VALUE | random | scripted")
    parser.add_argument("--sets", nargs="+", default=["normal"], type=cli.choice(sorted(EVAL_SETS)),
                        help=f"of {sorted(EVAL_SETS)}")
    parser.add_argument("--count", type=cli.integer(1, MAX_CLOTHS), default=10, help="cloths per set")
    parser.add_argument("--first-index", type=cli.integer(0, MAX_CLOTHS - 1), default=0,
                        help="first cloth index (to split a run)")
    parser.add_argument("--interactions", type=cli.positive_int, default=INTERACTIONS)
    parser.add_argument("--min-move-m", type=cli.number(0.0, MAX_MIN_MOVE_M), default=0.0,
                        help="qdp and fixed: places nearer the pick than this are not considered [m] (0 = none)")
    parser.add_argument("--place-margin-m", type=cli.number(0.0, MAX_PLACE_MARGIN_M), default=0.0,
                        help="qdp and fixed: places nearer the workspace's edge than this are not considered [m] "
                             "(0 = none)")
    parser.add_argument("--train-config", type=_train_config_file, default=None,
                        help="physics/action config (config/train.yaml)")
    add_override_argument(parser)  # what `random` and `scripted` act with, and the physics
    parser.add_argument("--with-arm", action="store_true",
                        help="execute with the Panda under impedance control at 1 kHz (about 10x slower), from the "
                             "same starts as the fast gripper's evaluation")
    parser.add_argument("--no-self-filter", action="store_true",
                        help="with --with-arm: leave the arm in the policies' images (by default its pixels are shown "
                             "as bare table, from its joint positions, as in training)")
    parser.add_argument("--workers", type=cli.positive_int, default=1,
                        help="episodes as Ray tasks, this many at a time (at most this machine's cores, or a "
                             "cluster's with --ray-address); the same results as 1 (1: in this process)")
    parser.add_argument("--ray-address", type=_address, default=None,
                        help="run the episodes on this running Ray cluster (HOST:PORT; default RAY_ADDRESS)")
    parser.add_argument("--target-coverage", type=target_coverage_value, default=None,
                        help="end an episode once a move has brought the coverage to this (default: no target)")
    parser.add_argument("--stop-q", type=cli.number(), default=None,
                        help="qdp and fixed: end an episode before a move whose Q3 (the greedy move's value under the "
                             "coverage-change reward) is below this; choose it on training cloths with "
                             "`qdp_compare DIR --choose-stop-q` (default: no value rule)")
    parser.add_argument("--out", type=cli.output_dir, default=Path("outputs/eval"))
    args = parser.parse_args(argv)
    plan = check_evaluation(args.methods, args.sets, args.count, args.interactions, args.out, args.train_config,
                            args.first_index, tuple(args.overrides), args.min_move_m, args.place_margin_m,
                            args.with_arm, not args.no_self_filter, args.workers, args.ray_address,
                            args.target_coverage, args.stop_q)
    if cli.check_only():
        return cli.checked(PROG)
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.tools.ray_runtime import RayPlacementError

    try:
        rows = run(plan)
    except (CheckpointError, RayPlacementError) as exc:  # a file changed, or a cluster short of CPUs, meanwhile
        raise cli.RunError(str(exc)) from exc
    print((args.out / "results.md").read_text())
    best = max(rows, key=lambda r: r["improvement_mean"])
    print(f"RESULT best_method={best['method']} improvement={best['improvement_mean']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
