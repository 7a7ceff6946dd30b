"""The paper's evaluation protocol, ROS-free: seeded held-out cloths, a budget of interactions, one episode loop.

Each evaluation cloth is crumpled from its own seed (set seed * 1000 + index), so every method starts from the
same cloths; none is a training cloth (training seeds differ). An episode depends on its set, method and index
only (the env is rebuilt from the cloth's seed at each reset), so any split of the episodes over processes gives
the same episodes (qdp_policy.tools.eval_parallel runs them as Ray tasks). qdp_evaluate is the command line.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_policy.core.episodes import Episode, move_record
from qdp_policy.core.eval_methods import make_actor, method_label, parse_method
from qdp_policy.core.stop import FAILED, StopRule

MIXED = "mixed"
"""The preset of the set whose cloths cycle through every size preset."""
FOLDED_SETS = frozenset({"folded"})

EVAL_SETS: dict[str, tuple[str, int]] = {"train": ("normal", 1000), "normal": ("normal", 2000),
                                         "large": ("large", 3000), "towel": ("towel", 4000), "napkin": ("napkin", 5000),
                                         "chequered_rag": ("chequered_rag", 6000), "mixed": (MIXED, 11000),
                                         "folded": ("normal", 12000), "train_mixed": (MIXED, 13000)}
"""Evaluation set name -> (cloth size preset, seed); training uses other seeds. `large` .. `chequered_rag` are the
sizes of the paper's Table I cloths (its real towel, napkin and chequered rag), with the sim's randomised
materials. `train` holds normal cloths from the training distribution that no evaluation uses, for choosing
deployment settings (the stop rule's threshold, a fixed parameter value) on cloths other than the evaluation's;
`train_mixed` does the same for `mixed`.
`mixed` cycles through every size preset by cloth index (cloth i: SIZE_PRESETS' i % 5-th), crumpled; `folded` holds
flat normal cloths with one corner folded over them (cloth i: FOLD_KINDS' i % 2-th), see `episode_start`."""
INTERACTIONS = 10
"""The paper's budget of interactions per episode."""
_SET_SEEDS = sorted(seed for _, seed in EVAL_SETS.values())
MAX_CLOTHS = 1000 * min(b - a for a, b in zip(_SET_SEEDS, _SET_SEEDS[1:]))
"""Cloth indices stay below this (1 000 000), so that no two sets share a cloth's seed (set seed * 1000 + index)."""

def episode_start(cloth_set: str, index: int):
    """The env.Start of cloth `index` of `cloth_set` (None: crumpled, of the set's size preset)."""
    # deferred: the sim and the env bring pybullet, loaded only when episodes run
    from qdp_franka_sim.core.config import SIZE_PRESETS
    from qdp_policy.core.env import Start
    from qdp_policy.core.parameter_runs import FOLD_KINDS

    preset, _seed = EVAL_SETS[cloth_set]
    if preset == MIXED:
        return Start(preset=tuple(SIZE_PRESETS)[index % len(SIZE_PRESETS)])
    if cloth_set in FOLDED_SETS:
        return Start(fold=FOLD_KINDS[index % len(FOLD_KINDS)])
    return None


Job = tuple[str, str, int]
"""One episode to run: (set, method as given on the command line, cloth index)."""


@dataclass(frozen=True)
class EvalSetup:
    """What every episode of one evaluation shares (each Ray task gets it from the object store)."""

    interactions: int
    train_config: Path | None = None
    overrides: tuple[str, ...] = ()
    min_move_m: float = 0.0
    place_margin_m: float = 0.0
    with_arm: bool = False
    self_filter: bool = True
    target_coverage: float | None = None
    """End an episode once a move has brought the coverage to this (None: no target)."""
    stop_q: float | None = None
    """End an episode before a move whose Q3 is below this (`qdp` and `fixed` only; None: no value rule)."""

    def rule(self) -> StopRule:
        return StopRule(self.interactions, self.target_coverage, self.stop_q)

    def config(self):
        from qdp_policy.core.train_config import load_train_config

        return load_train_config(self.train_config, self.overrides)


def episode_jobs(methods: list[str], sets: list[str], count: int, first_index: int = 0) -> list[Job]:
    """The evaluation's episodes as (set, method, cloth index), in the order results are written: set by set,
    method by method, cloth by cloth. An unknown set, a method that cannot be parsed or cloth indices outside
    0 .. MAX_CLOTHS - 1 (none, too) are refused here."""
    if not (count >= 1 and first_index >= 0 and first_index + count <= MAX_CLOTHS):
        raise ValueError(f"cloths {first_index}..{first_index + count - 1} are not allowed: at least one, with indices "
                         f"from 0 to {MAX_CLOTHS - 1}")
    for cloth_set in sets:
        if cloth_set not in EVAL_SETS:
            raise ValueError(f"unknown evaluation set {cloth_set!r}; allowed: {sorted(EVAL_SETS)}")
    for text in methods:
        parse_method(text)
    return [(cloth_set, text, i) for cloth_set in sets for text in methods
            for i in range(first_index, first_index + count)]


def run_episode(env, act, rng_seed: int, interactions: int | StopRule, start=None
                ) -> tuple[list[float], list[float], int, list[tuple[float, float, float, float]], list[float],
                           list[dict], str]:
    """(coverages from the start on, theta per interaction, grasps, pick and place xy per interaction, Q3 of
    each move or NaN, each interaction's move_record, why it ended). `interactions`: the budget, or the StopRule
    that ends the episode (the budget, the target coverage, the greedy move's Q3); `start`: the env.Start of the
    cloth (None: crumpled, of the env's size preset)."""
    from qdp_policy.core.env import EpisodeFailed
    from qdp_policy.core.mvp import NoValidAction

    rule = interactions if isinstance(interactions, StopRule) else StopRule(interactions)
    rng = np.random.default_rng(rng_seed)
    obs = env.reset(rng, start=start)
    coverages, thetas, grasps, actions, q_values, moves = [env.start_coverage], [], 0, [], [], []
    act_rng = np.random.default_rng(rng_seed + 1)
    stop = None
    while stop is None:
        stop = rule.before_deciding(len(moves), coverages[-1])
        if stop is not None:
            break
        try:
            goal, theta, q = act(obs, env, act_rng)
            stop = rule.before_moving(q)
            if stop is not None:
                break
            obs, reward, info = env.step(goal)
        except (EpisodeFailed, NoValidAction) as exc:
            print(f"[eval] episode failed ({exc}); counting the coverage so far", flush=True)
            stop = FAILED
            break
        coverages.append(reward)
        thetas.append(float(theta))
        q_values.append(float(q))
        grasps += int(info.grasp_success)
        actions.append((float(goal.pick_m[0]), float(goal.pick_m[1]), float(goal.place_m[0]), float(goal.place_m[1])))
        moves.append(move_record(len(moves) + 1, theta, goal, info))
    return coverages, thetas, grasps, actions, q_values, moves, stop


def _moves_summary(moves: list[dict]) -> str:
    """'grasps 8/10, grasp distance median 1.2 cm, 1 aborted, 0 rejected' for the log line."""
    dist = [m["grasp_distance_m"] for m in moves if not np.isnan(m["grasp_distance_m"])]
    median = f"{100 * float(np.median(dist)):.1f} cm" if dist else "-"
    return (f"grasps {sum(m['grasp'] for m in moves)}/{len(moves)}, grasp distance median {median}, "
            f"{sum(bool(m['failure']) for m in moves)} aborted, {sum(bool(m['rejected']) for m in moves)} rejected")


def run_jobs(setup: EvalSetup, jobs: list[Job]) -> list[Episode]:
    """Run `jobs` (from `episode_jobs`) in this process, one ClothEnv per set; the episodes in the jobs' order."""
    # deferred: the env brings pybullet and pinocchio, loaded only when episodes run
    from qdp_policy.core.env import ClothEnv
    from qdp_primitives.core.executor import ARM_TIME_STEP_S

    cfg = setup.config()
    sim_base, prims = cfg.sim_config(), cfg.primitives()
    spec_default = cfg.action.spec(prims)
    rule = setup.rule()
    results: dict[int, Episode] = {}
    for cloth_set in dict.fromkeys(job[0] for job in jobs):
        preset, seed = EVAL_SETS[cloth_set]
        sim = sim_base if preset == MIXED else dataclasses.replace(
            sim_base, cloth=dataclasses.replace(sim_base.cloth, size_preset=preset))
        crumple_dt = None
        if setup.with_arm:  # crumpled in the arm's world before the arm is added, with the fast gripper's step
            sim, crumple_dt = dataclasses.replace(sim, with_arm=True, physics=dataclasses.replace(
                sim.physics, time_step_s=ARM_TIME_STEP_S)), sim.physics.time_step_s
        with ClothEnv(sim, prims, cfg.net.image_side_px, setup.interactions, crumple_dt, setup.self_filter) as env:
            actors: dict[str, tuple[str, Callable]] = {}
            for k, (job_set, text, i) in enumerate(jobs):
                if job_set != cloth_set:
                    continue
                if text not in actors:
                    _label, kind, path, value = parse_method(text)
                    act, _spec = make_actor(kind, path, value, spec_default, sim.workspace, setup.min_move_m,
                                            setup.place_margin_m)
                    actors[text] = (method_label(text, setup.min_move_m, setup.place_margin_m, rule), act)
                label, act = actors[text]
                t0 = time.perf_counter()
                covs, thetas, grasps, actions, qs, moves, stop = run_episode(env, act, seed * 1000 + i, rule,
                                                                          episode_start(cloth_set, i))
                results[k] = Episode(label, cloth_set, i, np.array(covs, float),
                                     np.array(actions, float).reshape(-1, 4), np.array(qs, float),
                                     np.array(thetas, float), stop, grasps, time.perf_counter() - t0, tuple(moves))
                print(f"[eval] {cloth_set} {label} cloth {i}: coverage {covs[0]:.3f} -> max {max(covs):.3f} "
                      f"(final {covs[-1]:.3f}) in {time.perf_counter() - t0:.0f} s; {_moves_summary(moves)}; "
                      f"ended: {stop}", flush=True)
    return [results[k] for k in range(len(jobs))]
