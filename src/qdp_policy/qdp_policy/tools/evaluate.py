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
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qdp_policy.core.eval_methods import VALUED, make_actor, parse_method
from qdp_policy.core.evaluation import EVAL_SETS, INTERACTIONS, EvalSetup, episode_jobs
from qdp_policy.tools.eval_outputs import summarise, write_outputs
from qdp_policy.tools.eval_parallel import run_jobs_in_parallel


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
    policy trained on the coverage-change reward); each episode records why it ended."""
    from qdp_policy.core.stop import checkpoint_value_stop_problem
    from qdp_primitives.core.executor import ARM_TIME_STEP_S  # deferred: brings pinocchio

    setup = EvalSetup(interactions, train_config, tuple(overrides), min_move_m, place_margin_m, with_arm,
                      self_filter, target_coverage, stop_q)
    rule = setup.rule()  # refuses a bad target or threshold before anything runs
    if stop_q is not None:
        valued = [parse_method(text) for text in methods if parse_method(text)[1] in VALUED]
        if not valued:
            raise ValueError("--stop-q applies to qdp=CKPT and fixed=CKPT:VALUE methods (they have a Q3); none given")
        for _label, _kind, path, _value in valued:
            problem = checkpoint_value_stop_problem(Path(path))
            if problem:
                raise ValueError(problem)
    cfg = setup.config()
    sim_base = cfg.sim_config()
    jobs = episode_jobs(methods, sets, count, first_index)
    if workers > 1 or ray_address:  # a checkpoint or value error is this process's to report, before Ray starts
        spec_default = cfg.action.spec(cfg.primitives())
        for text in methods:
            _label, kind, path, value = parse_method(text)
            make_actor(kind, path, value, spec_default, sim_base.workspace, min_move_m, place_margin_m)
    results = run_jobs_in_parallel(setup, jobs, workers, ray_address)
    rows = summarise(results)
    header = (f"Evaluation: {interactions} interactions, {count} cloths per set (seeds {first_index}..."
              f"{first_index + count - 1}), physics grid {sim_base.physics.grid_per_edge}, dt "
              f"{sim_base.physics.time_step_s} s, "
              + (f"the arm (impedance control, physics at {ARM_TIME_STEP_S} s, "
                 f"{'arm filtered out of the images' if self_filter else 'arm in view'})" if with_arm
                 else "fast gripper")
              + (f"; stop rule: target coverage {rule.target_coverage}" if rule.target_coverage is not None else "")
              + (f"; stop before a move whose Q3 < {rule.q_threshold:g}" if rule.q_threshold is not None else ""))
    write_outputs(out, results, rows, header)
    return rows


def main(argv: list[str] | None = None) -> int:
    from qdp_policy.core.train_config import add_override_argument

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", nargs="+", required=True,
                        help="qdp=CKPT | mvp=CKPT[:VALUE] | fixed=CKPT:VALUE | random | scripted")
    parser.add_argument("--sets", nargs="+", default=["normal"], help=f"of {sorted(EVAL_SETS)}")
    parser.add_argument("--count", type=int, default=10, help="cloths per set")
    parser.add_argument("--first-index", type=int, default=0, help="first cloth index (to split a run)")
    parser.add_argument("--interactions", type=int, default=INTERACTIONS)
    parser.add_argument("--min-move-m", type=float, default=0.0,
                        help="qdp and fixed: places nearer the pick than this are not considered [m] (0 = none)")
    parser.add_argument("--place-margin-m", type=float, default=0.0,
                        help="qdp and fixed: places nearer the workspace's edge than this are not considered [m] "
                             "(0 = none)")
    parser.add_argument("--train-config", type=Path, default=None, help="physics/action config (config/train.yaml)")
    add_override_argument(parser)  # what `random` and `scripted` act with, and the physics
    parser.add_argument("--with-arm", action="store_true",
                        help="execute with the Panda under impedance control at 1 kHz (about 10x slower), from the "
                             "same starts as the fast gripper's evaluation")
    parser.add_argument("--no-self-filter", action="store_true",
                        help="with --with-arm: leave the arm in the policies' images (by default its pixels are shown "
                             "as bare table, from its joint positions, as in training)")
    parser.add_argument("--workers", type=int, default=1,
                        help="episodes as Ray tasks, this many at a time (at most this machine's cores, or a "
                             "cluster's with --ray-address); the same results as 1 (1: in this process)")
    parser.add_argument("--ray-address", default=None,
                        help="run the episodes on this running Ray cluster (HOST:PORT; default RAY_ADDRESS)")
    parser.add_argument("--target-coverage", type=float, default=None,
                        help="end an episode once a move has brought the coverage to this (default: no target)")
    parser.add_argument("--stop-q", type=float, default=None,
                        help="qdp and fixed: end an episode before a move whose Q3 (the greedy move's value under the "
                             "coverage-change reward) is below this; choose it on training cloths with "
                             "`qdp_compare DIR --choose-stop-q` (default: no value rule)")
    parser.add_argument("--out", type=Path, default=Path("outputs/eval"))
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be 1 or more, got {args.workers}")
    from qdp_policy.core.checkpoint import CheckpointError
    from qdp_policy.tools.ray_runtime import RayPlacementError

    try:
        rows = evaluate(args.methods, args.sets, args.count, args.interactions, args.out, args.train_config,
                        args.first_index, tuple(args.overrides), args.min_move_m, args.place_margin_m,
                        args.with_arm, not args.no_self_filter, args.workers, args.ray_address,
                        args.target_coverage, args.stop_q)
    except (CheckpointError, ValueError, RayPlacementError) as exc:
        print(f"qdp_evaluate: {exc}", file=sys.stderr)
        return 2
    print((args.out / "results.md").read_text())
    best = max(rows, key=lambda r: r["improvement_mean"])
    print(f"RESULT best_method={best['method']} improvement={best['improvement_mean']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
