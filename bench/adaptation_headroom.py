"""How much could choosing the primitive's parameter per state gain over the best fixed value? The headroom.

From every state every value of the parameter (P-n-P lift height h, config/primitives.yaml's `lift_heights_m`;
the dynamic primitive's mid-point speed v, `mid_speeds_mps`) is run twice with the fast gripper, the second time
with the place moved PERTURB_MM in a seeded direction (the replicate). The state is rebuilt in the same world from
its seed before every run (checked bit for bit), so the runs differ only in the goal. Reported per distribution
(qdp_policy.core.headroom): the cross-validated oracle headroom H = mean over states of the replicate's gain at
the first run's best value, minus the replicate's mean gain at the best fixed value chosen on the first runs, with
a 95 % bootstrap interval over cloths; the replicates' mean |difference|; how often each value is a state's best.

State distributions (seeds 7 000 000-7 399 999, a region neither training nor any evaluation set uses):
- `crumpled`: normal cloths crumpled in place (`tasks.crumple_fresh`), the scripted corner rule's pick and place
  (as bench/parameter_sensitivity.py);
- `policy`: the shipped policy's own states: a seeded episode of models/qdp_policy.pt (greedy, as qdp_evaluate
  runs it) replayed move by move up to step k (1, 2, 3 in turn; checked to reproduce the episode's coverage
  there, printed), with the policy's greedy pick and place at that step;
- `folded`: a flat normal cloth with one corner laid over it in the world, towards the opposite corner or along
  the longer edge (`parameter_runs.fold_fresh`: the rest shape stays flat), the scripted rule;
- `sizes`: crumpled cloths of config/sim.yaml's size presets in turn (normal, large, towel, napkin,
  chequered_rag), the scripted rule; the table adds each preset's best fixed value.

`--physics train` is the shipped policy's training physics (config/train_8x8.yaml: 8 x 8, dt 4 ms, 7 cm grasp
radius), `eval` the evaluation physics (config/train.yaml: 12 x 12, dt 2.5 ms). Writes one row per run to
`--out`/headroom.csv as it goes (`--resume` skips the rows already there) and the tables' numbers to
summary.csv; prints the tables (qdp_policy.tools.headroom_report.render_headroom); last line `RESULT key=value ...`.

    .venv/bin/python bench/adaptation_headroom.py [--quick] [--physics train|eval] [--states N] [--v-states N]
        [--parameters lift_height_m mid_speed_mps] [--distributions crumpled policy folded sizes] [--out DIR]
        [--resume]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_franka_sim.core.config import SIZE_PRESETS, SimConfig
from qdp_franka_sim.core.scripted import scripted_corner_action
from qdp_franka_sim.core.tasks import CrumpleFailed, crumple_fresh
from qdp_franka_sim.core.world import ClothExplodedError, ClothWorld
from qdp_policy.core.env import MAX_CRUMPLE_REDRAWS, ClothEnv
from qdp_policy.core.eval_methods import make_actor
from qdp_policy.core.evaluation import run_episode
from qdp_policy.core.parameter_runs import FOLD_KINDS, fold_fresh, make_goal, same_start
from qdp_policy.core.train_config import load_train_config
from qdp_policy.tools.headroom_report import RUN_COLUMNS, read_runs, render_headroom, summarise, write_summary
from qdp_primitives.core.executor import FastExecutor
from qdp_primitives.core.primitives import GoalError, PrimitiveConfig, PrimitiveGoal

ROOT = Path(__file__).resolve().parent.parent
PHYSICS = {"train": ROOT / "config" / "train_8x8.yaml", "eval": ROOT / "config" / "train.yaml"}
"""--physics -> the training config whose physics (`sim_config`) the runs use."""
POLICY = ROOT / "models" / "qdp_policy.pt"
PARAMETERS = {"lift_height_m": ("pick_and_place", "lift_heights_m"), "mid_speed_mps": ("dynamic", "mid_speeds_mps")}
"""Swept parameter -> (primitive, its value set in config/primitives.yaml)."""
DISTRIBUTIONS = ("crumpled", "policy", "folded", "sizes")
SEED_BASE = {"crumpled": 7_000_000, "folded": 7_100_000, "sizes": 7_200_000, "policy": 7_300_000}
"""First seed of each distribution; a policy episode takes two seeds (its start and its actor's)."""
PERTURB_MM = 3.0
"""The replicate's place is this far from the first run's [mm]."""
POLICY_STEPS = (1, 2, 3)
"""The policy's states: episode i's after POLICY_STEPS[i % 3] of its moves."""


@dataclass(frozen=True)
class State:
    """One start: where it comes from, and the cloth it belongs to (the bootstrap resamples cloths)."""

    distribution: str
    seed: int
    preset: str = "normal"
    step: int = 0
    """policy: the state after this many of the episode's moves."""
    fold: str = ""

    @property
    def key(self) -> str:
        return f"{self.distribution}:{self.seed}" + (f":{self.step}" if self.distribution == "policy" else "")

    @property
    def cloth(self) -> str:
        return f"{self.distribution}:{self.seed}"


def states(distribution: str, count: int, policy_steps: tuple[int, ...]) -> list[State]:
    """`count` states of `distribution` (`policy`: one per episode, after `policy_steps[i % len]` moves)."""
    base = SEED_BASE[distribution]
    presets = tuple(SIZE_PRESETS)
    if distribution == "policy":
        return [State("policy", base + 2 * i, step=policy_steps[i % len(policy_steps)]) for i in range(count)]
    if distribution == "folded":
        return [State("folded", base + i, fold=FOLD_KINDS[i % len(FOLD_KINDS)]) for i in range(count)]
    if distribution == "sizes":
        return [State("sizes", base + i, preset=presets[i % len(presets)]) for i in range(count)]
    return [State("crumpled", base + i) for i in range(count)]


@dataclass
class Episode:
    """A seeded episode of the shipped policy: its goals and the coverage before each (and after the last)."""

    goals: list[PrimitiveGoal]
    coverages: list[float]


class Bench:
    """One physics' world, the policy's episodes (made on first use), and the runs."""

    def __init__(self, physics: str, perturb_mm: float) -> None:
        cfg = load_train_config(PHYSICS[physics])
        self.physics, self.perturb_mm = physics, perturb_mm
        self.sim: SimConfig = cfg.sim_config()
        self.prims: PrimitiveConfig = cfg.primitives()
        self.env = ClothEnv(self.sim, self.prims, cfg.net.image_side_px)
        self.world: ClothWorld = self.env.world
        self.spec = cfg.action.spec(self.prims)
        self.episodes: dict[int, Episode] = {}
        self._act: Callable | None = None
        self._starts: dict[str, np.ndarray] = {}

    def close(self) -> None:
        self.env.close()

    def episode(self, seed: int, steps: int) -> Episode:
        """The policy's episode from `seed` up to its move at step `steps`, as qdp_evaluate runs it (a longer
        episode from the same seed begins with the same moves)."""
        have = self.episodes.get(seed)
        if have is not None and len(have.goals) > steps:
            return have
        if self._act is None:
            self._act, _spec = make_actor("qdp", str(POLICY), None, self.spec, self.sim.workspace)
        goals: list[PrimitiveGoal] = []

        def act(obs, env, rng):
            goal, theta, q = self._act(obs, env, rng)
            goals.append(goal)
            return goal, theta, q

        coverages = run_episode(self.env, act, seed, steps + 1)[0]
        if len(coverages) < steps + 2:
            raise CrumpleFailed(f"policy episode {seed} ended after {len(coverages) - 1} moves, before step {steps}")
        self.episodes[seed] = Episode(goals, coverages)
        return self.episodes[seed]

    def build(self, state: State) -> tuple[FastExecutor, np.ndarray, np.ndarray]:
        """Put the world in `state`; (the executor to run from, pick, place) of its rule."""
        rng = np.random.default_rng(state.seed)
        ranges = dataclasses.replace(self.sim.cloth, size_preset=state.preset, width_m=None, length_m=None)
        if state.distribution == "policy":
            episode = self.episode(state.seed, state.step)
            crumple_fresh(self.world, rng, max_redraws=MAX_CRUMPLE_REDRAWS - 1)  # as ClothEnv.reset
            executor = FastExecutor(self.world, self.prims, self.sim.workspace)
            for goal in episode.goals[:state.step]:
                try:
                    executor.run(goal)
                except GoalError:
                    pass  # rejected in the episode too: nothing moved
            pick, place = episode.goals[state.step].pick_m, episode.goals[state.step].place_m
        else:
            if state.distribution == "folded":
                fold_fresh(self.world, rng, ranges, state.fold)
            else:
                crumple_fresh(self.world, rng, ranges)
            executor = FastExecutor(self.world, self.prims, self.sim.workspace)
            pick, place = scripted_corner_action(self.world)
        first = self._starts.get(state.key)
        self._starts[state.key] = same_start(self.world, first, f"{self.physics} {state.key}")
        if first is None and state.distribution == "policy":
            replayed, recorded = self.world.coverage(), self.episodes[state.seed].coverages[state.step]
            print(f"  replay check {state.key}: the episode's coverage at step {state.step} {recorded:.4f}, "
                  f"replayed {replayed:.4f} ({'equal' if replayed == recorded else 'DIFFERENT'})", flush=True)
            if replayed != recorded:
                raise RuntimeError(f"{state.key}: replaying the episode gives coverage {replayed} at step "
                                   f"{state.step}, not the episode's {recorded}")
        return executor, np.asarray(pick, float), np.asarray(place, float)

    def perturbed(self, state: State, place: np.ndarray) -> np.ndarray:
        """`place` moved `perturb_mm` in the table plane, in a direction drawn from the state's seed (turned by
        45 degree steps until the point lies in the workspace: a fixed rule's places often lie on its edge)."""
        angle = np.random.default_rng([state.seed, state.step, 1]).uniform(0.0, 2.0 * np.pi)
        for turn in np.arange(8) * np.pi / 4:
            moved = place + 1e-3 * self.perturb_mm * np.array([np.cos(angle + turn), np.sin(angle + turn), 0.0])
            if self.sim.workspace.violation(moved) is None:
                return moved
        raise GoalError(f"no point {self.perturb_mm:g} mm from the place {place.tolist()} lies in the workspace")

    def run(self, state: State, parameter: str, value: float, replicate: int) -> dict:
        """One run: the row of RUN_COLUMNS."""
        primitive = PARAMETERS[parameter][0]
        row = {"physics": self.physics, "parameter": parameter, "distribution": state.distribution,
               "state": state.key, "cloth": state.cloth, "preset": state.preset, "seed": state.seed,
               "step": state.step, "actor": "policy" if state.distribution == "policy" else "scripted",
               "value": f"{value:g}", "replicate": replicate, "start_coverage": "", "coverage_after": "",
               "gain_pp": "", "problem": ""}
        try:
            executor, pick, place = self.build(state)
        except CrumpleFailed as exc:
            return {**row, "problem": f"no start: {exc}"}
        start = self.world.coverage()
        try:
            place = self.perturbed(state, place) if replicate else place
            result = executor.run(make_goal(primitive, parameter, value, pick, place))
        except (ClothExplodedError, GoalError) as exc:
            return {**row, "start_coverage": f"{start:.6f}", "problem": str(exc).replace("\n", " ")[:200]}
        return {**row, "start_coverage": f"{start:.6f}", "coverage_after": f"{result.coverage_after:.6f}",
                "gain_pp": f"{100.0 * (result.coverage_after - start):.4f}"}


def run_key(row: dict) -> tuple[str, ...]:
    return tuple(str(row[k]) for k in ("physics", "parameter", "distribution", "state", "value", "replicate"))


def sweep(bench: Bench, plan: list[tuple[str, str, list[State], list[float]]], csv_path: Path, resume: bool) -> int:
    """Run every (parameter, distribution, state, value, replicate) of `plan` not yet in `csv_path` (with
    `resume`), appending each row as it is done; returns the number of runs made."""
    done = {run_key(r) for r in read_runs(csv_path)} if resume and csv_path.exists() else set()
    if not resume or not csv_path.exists():
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        with csv_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(RUN_COLUMNS)
    made, start = 0, time.perf_counter()
    with csv_path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=RUN_COLUMNS)
        for parameter, distribution, chosen, values in plan:
            for n, state in enumerate(chosen):
                for value in values:
                    for replicate in (0, 1):
                        key = (bench.physics, parameter, distribution, state.key, f"{value:g}", str(replicate))
                        if key in done:
                            continue
                        row = bench.run(state, parameter, value, replicate)
                        writer.writerow(row)
                        fh.flush()
                        made += 1
                        if row["problem"]:
                            print(f"  {state.key} {parameter}={value:g} rep {replicate}: {row['problem']}", flush=True)
                print(f"  {bench.physics} {parameter} {distribution}: state {n + 1}/{len(chosen)} done "
                      f"({made} runs, {time.perf_counter() - start:.0f} s)", flush=True)
    return made


def quick_values(values: tuple[float, ...]) -> list[float]:
    """The extremes and the middle."""
    return [values[0], values[len(values) // 2], values[-1]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="2 states per distribution (1 policy episode at step 1), 3 values per parameter")
    parser.add_argument("--physics", choices=tuple(PHYSICS), default="train",
                        help="train: config/train_8x8.yaml's (the shipped policy's); eval: config/train.yaml's")
    parser.add_argument("--parameters", nargs="+", choices=tuple(PARAMETERS), default=list(PARAMETERS))
    parser.add_argument("--distributions", nargs="+", choices=DISTRIBUTIONS, default=list(DISTRIBUTIONS))
    parser.add_argument("--states", type=int, default=None,
                        help="states per distribution for h (policy: episodes; default 12, --quick 2)")
    parser.add_argument("--v-states", type=int, default=None, help="states per distribution for v (default: --states)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="the policy's episodes for h (a state each; default 6, --quick 1)")
    parser.add_argument("--v-episodes", type=int, default=None,
                        help="the policy's episodes for v (default: --episodes)")
    parser.add_argument("--policy-steps", type=int, nargs="+", default=None,
                        help=f"episode i's state after the i-th of these numbers of moves, in turn (default "
                             f"{list(POLICY_STEPS)}, --quick 1)")
    parser.add_argument("--perturb-mm", type=float, default=PERTURB_MM, help="the replicate's place offset [mm]")
    parser.add_argument("--out", type=Path, default=None,
                        help="where headroom.csv and summary.csv go (default results/headroom, --quick "
                             "outputs/headroom_quick)")
    parser.add_argument("--resume", action="store_true", help="skip the runs already in --out/headroom.csv")
    args = parser.parse_args()
    count = args.states or (2 if args.quick else 12)
    v_count = args.v_states or count
    episodes = args.episodes or (1 if args.quick else 6)
    v_episodes = args.v_episodes or episodes
    out = args.out or ROOT / ("outputs/headroom_quick" if args.quick else "results/headroom")
    steps = tuple(args.policy_steps or ((1,) if args.quick else POLICY_STEPS))
    if min(count, v_count, episodes, v_episodes) < 1 or min(steps) < 0 or not args.perturb_mm > 0:
        parser.error("--states, --v-states, --episodes and --v-episodes must be >= 1, --policy-steps >= 0 and "
                     "--perturb-mm > 0")
    bench = Bench(args.physics, args.perturb_mm)
    plan = []
    for parameter in args.parameters:
        values = getattr(bench.prims, PARAMETERS[parameter][1])
        values = quick_values(values) if args.quick else list(values)
        sizes = {"policy": episodes, "other": count} if parameter == "lift_height_m" else \
            {"policy": v_episodes, "other": v_count}
        plan += [(parameter, d, states(d, sizes["policy" if d == "policy" else "other"], steps), values)
                 for d in args.distributions]
    csv_path = out / "headroom.csv"
    print(f"adaptation_headroom: {args.physics} physics (grid {bench.sim.physics.grid_per_edge}^2, dt "
          f"{bench.sim.physics.time_step_s * 1e3:g} ms, grasp radius {bench.sim.gripper.grasp_radius_m * 100:g} cm), "
          f"fast gripper, {count} states per distribution for h, {v_count} for v ({episodes} and {v_episodes} policy "
          f"episodes at steps {list(steps)}), replicate place offset "
          f"{args.perturb_mm:g} mm; rows to {csv_path}", flush=True)
    t0 = time.perf_counter()
    try:
        made = sweep(bench, plan, csv_path, args.resume)
    finally:
        bench.close()
    rows = read_runs(csv_path)
    summary = summarise(rows)
    write_summary(summary, out / "summary.csv")
    print(f"\n{made} runs in {time.perf_counter() - t0:.0f} s\n")
    print(render_headroom(csv_path))
    mine = [s for s in summary if s["physics"] == args.physics]
    failed = sum(1 for r in rows if r["physics"] == args.physics and r["problem"])
    print("RESULT " + " ".join(f"headroom_pp_{s['parameter']}_{s['distribution']}={s['headroom_pp']:.2f}"
                               for s in mine)
          + f" max_headroom_pp={max((s['headroom_pp'] for s in mine), default=math.nan):.2f}"
          + f" max_upper_pp={max((s['headroom_high_pp'] for s in mine), default=math.nan):.2f}"
          + f" physics={args.physics} runs={made} failed_runs={failed}")


if __name__ == "__main__":
    main()
