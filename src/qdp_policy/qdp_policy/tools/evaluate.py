"""Evaluate policies with the paper's protocol: 10 interactions per episode on seeded held-out cloths.

    qdp_evaluate --methods qdp=models/qdp_policy.pt random fixed=models/qdp_policy.pt:0.5 \
                 --sets normal large --count 10 --out outputs/eval

Each evaluation cloth is crumpled from its own seed (set seed + index), so every method starts from the same
cloths; none is a training cloth (training seeds differ). Reported per method and set: the maximum coverage
reached within the episode (including the start) and the coverage improvement (max - start), both over the
flat area, mean and std over the cloths. QDP acts greedily on 13 rotations (0-180 degrees) with the depth
correction of the pick; a greedy place whose planned motion the primitives would reject gives way to the
next-best valid one (qdp_policy.core.policy). Writes `results.md`, `results.csv`, `episodes.csv` (per
episode the coverages, thetas, grasps, each interaction's pick and place xy and the Q3 of each move, for
`qdp` and `fixed`, and why the episode ended), `moves.csv` (per interaction what the executor saw: grasp
distance, TCP error at the grasp, release error, tracking error, aborts) and `coverage.png` to --out.
`--workers N` runs the episodes as Ray tasks, N at a time, on an embedded Ray (this machine's cores, loopback
only) or a cluster (`--ray-address`), with the same results (`run_jobs_in_parallel`). `--target-coverage C`
and `--stop-q T` end an episode as policy_node does (qdp_policy.core.stop): once a move has brought the
coverage to C, or before a move whose Q3 is below T.

Methods:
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
import csv
import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from qdp_policy.core.stop import FAILED, MAX_INTERACTIONS, StopRule, rule_label

EVAL_SETS: dict[str, tuple[str, int]] = {"train": ("normal", 1000), "normal": ("normal", 2000),
                                         "large": ("large", 3000), "towel": ("towel", 4000), "napkin": ("napkin", 5000),
                                         "chequered_rag": ("chequered_rag", 6000)}
"""Evaluation set name -> (cloth size preset, seed); training uses other seeds. The last three are the sizes of
the paper's Table I cloths (its real towel, napkin and chequered rag), with the sim's randomised materials. `train`
holds normal cloths from the training distribution that no evaluation uses, for choosing deployment settings (the
stop rule's threshold) on cloths other than the evaluation's."""
INTERACTIONS = 10


@dataclass
class EpisodeResult:
    method: str
    cloth_set: str
    index: int
    coverages: list[float]
    thetas: list[float]
    grasps: int
    wall_s: float
    actions: list[tuple[float, float, float, float]]
    """Per interaction the pick and place points in the table plane, (pick x, pick y, place x, place y) [m]."""
    q_values: list[float] = field(default_factory=list)
    """Per interaction the Q3 of the move made (its theta's), in the training's scaled reward units; NaN for
    methods without one (MVP, random, scripted)."""
    moves: list[dict] = field(default_factory=list)
    """Per interaction what the executor saw (MOVE_COLUMNS): the grasp's distances, the release's error, the
    tracking error and any abort; written to moves.csv."""
    stop: str = MAX_INTERACTIONS
    """Why the episode ended (qdp_policy.core.stop.STOP_REASONS)."""

    @property
    def start(self) -> float:
        return self.coverages[0]

    @property
    def max_coverage(self) -> float:
        return max(self.coverages)

    @property
    def improvement(self) -> float:
        return self.max_coverage - self.start


def _parse_method(text: str) -> tuple[str, str, str | None, float | None]:
    """'qdp=path' | 'mvp=path[:value]' | 'fixed=path:value' | 'random' | 'scripted' -> (label, kind, path, value)."""
    kind, _, rest = text.partition("=")
    if kind in ("random", "scripted") and not rest:
        return kind, kind, None, None
    if kind in ("mvp", "fixed") and ":" in rest:
        path, _, value = rest.rpartition(":")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"method {text!r}: the value after ':' must be a number ({kind}=CKPT:VALUE)") from None
        label = f"mvp({Path(path).stem}, {number:g})" if kind == "mvp" else f"fixed({number:g})"
        return label, kind, path, number
    if kind in ("qdp", "mvp") and rest:
        return f"{kind}({Path(rest).stem})", kind, rest, None
    raise ValueError(f"method {text!r} not understood; use qdp=CKPT, mvp=CKPT, mvp=CKPT:VALUE, fixed=CKPT:VALUE, "
                     "random or scripted")


def make_actor(kind: str, path: str | None, value: float | None, spec_default, workspace,
               min_move_m: float = 0.0, place_margin_m: float = 0.0) -> tuple[Callable, object]:
    """Returns (act(obs, env, rng) -> (goal, theta value, Q3 of the move or NaN), spec). `min_move_m`: the floor on the
    pick-to-place distance of `qdp` and `fixed`; `place_margin_m`: their places' margin from the workspace's
    edge (QdpPolicy)."""
    import torch

    from qdp_policy.core.inference import PolicyRunner
    from qdp_policy.core.policy import QdpPolicy

    if kind == "mvp":
        # deferred: only an MVP method needs these
        from qdp_common.config import dataclass_from_dict
        from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state
        from qdp_policy.core.mvp import MvpConfig, MvpNet, MvpPolicy, theta_index

        payload = load_checkpoint(Path(path))
        if payload["train_config"].get("method") != "mvp":
            raise CheckpointError(f"{path} is not an MVP checkpoint (trained with method "
                                  f"{payload['train_config'].get('method')!r})")
        mvp_cfg = dataclass_from_dict(MvpConfig, payload["train_config"]["mvp"], f"{path} mvp config")
        net = MvpNet(mvp_cfg)
        load_net_state(net, payload["net"], Path(path))
        spec = payload["action"]
        fixed = mvp_cfg.theta_value if value is None else value
        try:
            index = theta_index(spec, fixed)
        except ValueError as err:
            raise ValueError(f"mvp={path}{'' if value is None else f':{value:g}'}: {err}") from None
        mvp = MvpPolicy(net, mvp_cfg, spec, index, torch.device("cpu"))

        def act(obs, env, rng):
            return mvp.act(obs, rng).goal, fixed, math.nan
        return act, spec
    if kind in ("qdp", "fixed"):
        runner = PolicyRunner.from_checkpoint(path, workspace=workspace, min_move_m=min_move_m,
                                              place_margin_m=place_margin_m)
        policy, spec = runner.policy, runner.spec
        index = None
        if kind == "fixed":
            matches = [i for i, v in enumerate(spec.values) if abs(v - value) < 1e-9]
            if not matches:
                raise ValueError(f"fixed value {value} is not one of {spec.parameter}'s values {list(spec.values)}")
            index = matches[0]

        def act(obs, env, rng):
            def check(goal):  # the goal that will run: with the forced value for `fixed`
                return env.goal_problem(goal if index is None else spec.goal(goal.pick_m, goal.place_m, index))

            a = policy.act(obs, rng, epsilon=0.0, rotations=13, correct=True, check=check)
            theta = a.theta if index is None else index
            q = float(a.q_theta[theta]) if a.q_theta is not None else math.nan
            return spec.goal(a.pick_m, a.place_m, theta), spec.values[theta], q
        return act, spec
    spec = spec_default
    if kind == "random":
        from qdp_policy.core.nets import NetConfig, QdpNet

        policy = QdpPolicy(QdpNet(NetConfig(num_theta=spec.num_values)), spec, torch.device("cpu"))

        def act(obs, env, rng):
            a = policy.act(obs, rng, epsilon=1.0)
            return a.goal, spec.values[a.theta], math.nan
        return act, spec
    # deferred, as the other policies' imports: the scripted rule brings pybullet
    from qdp_franka_sim.core.scripted import scripted_corner_action
    from qdp_policy.core.actions import median_value

    mid = median_value(spec.values)
    idx = list(spec.values).index(mid)

    def act(obs, env, rng):
        pick, place = scripted_corner_action(env.world)
        place = np.array([*workspace.clip_xy(place[0], place[1]), 0.0])
        pick = np.array([pick[0], pick[1], max(float(pick[2]), 0.0)])
        return spec.goal(pick, place, idx), mid, math.nan
    return act, spec


MOVE_COLUMNS = ("step", "theta", "pick_z_m", "coverage_before", "coverage_after", "grasp", "grasp_distance_m",
                "grasp_tcp_error_m", "release_error_m", "tracking_rms_m", "tracking_max_m", "failure", "home_failure",
                "rejected")
"""moves.csv's columns after method, set and index: one row per interaction (StepInfo's diagnostics)."""


def move_record(step: int, theta: float, goal, info) -> dict:
    """One interaction's row of moves.csv (MOVE_COLUMNS) from its goal and StepInfo."""
    return {"step": step, "theta": float(theta), "pick_z_m": float(goal.pick_m[2]),
            "coverage_before": info.coverage_before, "coverage_after": info.coverage_after,
            "grasp": int(info.grasp_success), "grasp_distance_m": info.grasp_distance_m,
            "grasp_tcp_error_m": info.grasp_tcp_error_m, "release_error_m": info.release_error_m,
            "tracking_rms_m": info.tracking_rms_m, "tracking_max_m": info.tracking_max_m,
            "failure": info.failure or "", "home_failure": info.home_failure or "", "rejected": info.rejected or ""}


def run_episode(env, act, rng_seed: int, interactions: int | StopRule
                ) -> tuple[list[float], list[float], int, list[tuple[float, float, float, float]], list[float],
                           list[dict], str]:
    """(coverages from the start on, theta per interaction, grasps, pick and place xy per interaction, Q3 of
    each move or NaN, each interaction's move_record, why it ended). `interactions`: the budget, or the StopRule
    that ends the episode (the budget, the target coverage, the greedy move's Q3)."""
    from qdp_policy.core.env import EpisodeFailed
    from qdp_policy.core.mvp import NoValidAction

    rule = interactions if isinstance(interactions, StopRule) else StopRule(interactions)
    rng = np.random.default_rng(rng_seed)
    obs = env.reset(rng)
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
    dist = [m["grasp_distance_m"] for m in moves if not math.isnan(m["grasp_distance_m"])]
    median = f"{100 * float(np.median(dist)):.1f} cm" if dist else "-"
    return (f"grasps {sum(m['grasp'] for m in moves)}/{len(moves)}, grasp distance median {median}, "
            f"{sum(bool(m['failure']) for m in moves)} aborted, {sum(bool(m['rejected']) for m in moves)} rejected")


def summarise(results: list[EpisodeResult]) -> list[dict]:
    rows = []
    keys = sorted({(r.method, r.cloth_set) for r in results}, key=lambda k: (k[1], k[0]))
    for method, cloth_set in keys:
        sel = [r for r in results if r.method == method and r.cloth_set == cloth_set]
        mx = np.array([r.max_coverage for r in sel])
        imp = np.array([r.improvement for r in sel])
        final = np.array([r.coverages[-1] for r in sel])
        thetas = [t for r in sel for t in r.thetas]
        rows.append({"set": cloth_set, "method": method, "episodes": len(sel),
                     "max_coverage_mean": mx.mean(), "max_coverage_std": mx.std(),
                     "improvement_mean": imp.mean(), "improvement_std": imp.std(),
                     "final_coverage_mean": final.mean(), "start_mean": np.mean([r.start for r in sel]),
                     "theta_median": float(np.median(thetas)) if thetas else float("nan"),
                     "moves_mean": float(np.mean([len(r.thetas) for r in sel])),
                     "grasp_rate": sum(r.grasps for r in sel) / max(1, sum(len(r.thetas) for r in sel))})
    return rows


def write_outputs(out: Path, results: list[EpisodeResult], rows: list[dict], header: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    with (out / "episodes.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "set", "index", "coverages", "thetas", "grasps", "wall_s", "actions", "q_values",
                         "stop"])
        for r in results:
            writer.writerow([r.method, r.cloth_set, r.index, " ".join(f"{c:.4f}" for c in r.coverages),
                             " ".join(f"{t:g}" for t in r.thetas), r.grasps, f"{r.wall_s:.1f}",
                             " ".join(",".join(f"{v:.4f}" for v in a) for a in r.actions),
                             " ".join(f"{q:.4f}" for q in r.q_values), r.stop])
    with (out / "moves.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "set", "index", *MOVE_COLUMNS])
        for r in results:
            for m in r.moves:
                writer.writerow([r.method, r.cloth_set, r.index,
                                 *(f"{m[k]:.6f}" if isinstance(m[k], float) else m[k] for k in MOVE_COLUMNS)])
    lines = [header, "",
             "| set | method | episodes | start | max coverage | improvement | final | moves | median theta | grasps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['set']} | {row['method']} | {row['episodes']} | {row['start_mean']:.3f} | "
                     f"{row['max_coverage_mean']:.3f} ± {row['max_coverage_std']:.3f} | "
                     f"{row['improvement_mean']:+.3f} ± {row['improvement_std']:.3f} | "
                     f"{row['final_coverage_mean']:.3f} | {row['moves_mean']:.1f} | {row['theta_median']:g} | "
                     f"{row['grasp_rate']:.2f} |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    plot_curves(out / "coverage.png", results)


def plot_curves(path: Path, results: list[EpisodeResult]) -> None:
    """Mean coverage per interaction, one line per (method, set), drawn with OpenCV."""
    w, h, margin = 900, 520, 60
    img = np.full((h, w, 3), 255, np.uint8)
    cv2.rectangle(img, (margin, margin // 2), (w - 220, h - margin), (0, 0, 0), 1)
    colours = [(40, 160, 40), (200, 80, 30), (30, 30, 200), (150, 60, 150), (0, 150, 200), (90, 90, 90)]
    keys = sorted({(r.method, r.cloth_set) for r in results})
    x_of = lambda i: int(margin + i / INTERACTIONS * (w - 220 - margin))  # noqa: E731
    y_of = lambda c: int(h - margin - c * (h - 1.5 * margin))  # noqa: E731
    for tick in range(0, 11, 2):
        cv2.putText(img, f"{tick / 10:.1f}", (10, y_of(tick / 10) + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        cv2.putText(img, str(tick), (x_of(tick) - 5, h - margin + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for k, (method, cloth_set) in enumerate(keys):
        curves = [r.coverages for r in results if r.method == method and r.cloth_set == cloth_set]
        n = max(len(c) for c in curves)
        padded = np.array([c + [c[-1]] * (n - len(c)) for c in curves])
        mean = padded.mean(axis=0)
        colour = colours[k % len(colours)]
        pts = np.array([[x_of(i), y_of(m)] for i, m in enumerate(mean)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, lineType=cv2.LINE_AA)
        cv2.putText(img, f"{method} / {cloth_set}", (w - 210, 40 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    cv2.putText(img, "coverage vs interaction (mean)", (margin, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.imwrite(str(path), img)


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


def episode_jobs(methods: list[str], sets: list[str], count: int, first_index: int = 0) -> list[tuple[str, str, int]]:
    """The evaluation's episodes as (set, method, cloth index), in the order results are written: set by set,
    method by method, cloth by cloth. An unknown set or a method that cannot be parsed is refused here."""
    for cloth_set in sets:
        if cloth_set not in EVAL_SETS:
            raise ValueError(f"unknown evaluation set {cloth_set!r}; allowed: {sorted(EVAL_SETS)}")
    for text in methods:
        _parse_method(text)
    return [(cloth_set, text, i) for cloth_set in sets for text in methods
            for i in range(first_index, first_index + count)]


def run_jobs(setup: EvalSetup, jobs: list[tuple[str, str, int]]) -> list[EpisodeResult]:
    """Run `jobs` (from `episode_jobs`) in this process, one ClothEnv per set; results in the jobs' order. An
    episode depends on its set, method and index only (the env is rebuilt from the cloth's seed at each reset), so
    any split of the jobs over processes gives the same episodes."""
    # deferred: the env brings pybullet and pinocchio, loaded only when episodes run
    from qdp_policy.core.env import ClothEnv
    from qdp_primitives.core.executor import ARM_TIME_STEP_S

    cfg = setup.config()
    sim_base, prims = cfg.sim_config(), cfg.primitives()
    spec_default = cfg.action.spec(prims)
    results: dict[int, EpisodeResult] = {}
    for cloth_set in dict.fromkeys(job[0] for job in jobs):
        preset, seed = EVAL_SETS[cloth_set]
        sim = dataclasses.replace(sim_base, cloth=dataclasses.replace(sim_base.cloth, size_preset=preset))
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
                    label, kind, path, value = _parse_method(text)
                    act, _spec = make_actor(kind, path, value, spec_default, sim.workspace, setup.min_move_m,
                                            setup.place_margin_m)
                    if setup.min_move_m > 0.0 and kind in ("qdp", "fixed"):
                        label = f"{label[:-1]}, move >= {setup.min_move_m:g} m)"
                    if setup.place_margin_m > 0.0 and kind in ("qdp", "fixed"):
                        label = f"{label[:-1]}, edge >= {setup.place_margin_m:g} m)"
                    label = rule_label(label, setup.rule(), kind in ("qdp", "fixed"))
                    actors[text] = (label, act)
                label, act = actors[text]
                t0 = time.perf_counter()
                covs, thetas, grasps, actions, qs, moves, stop = run_episode(env, act, seed * 1000 + i, setup.rule())
                results[k] = EpisodeResult(label, cloth_set, i, covs, thetas, grasps, time.perf_counter() - t0,
                                           actions, qs, moves, stop)
                print(f"[eval] {cloth_set} {label} cloth {i}: coverage {covs[0]:.3f} -> max {max(covs):.3f} "
                      f"(final {covs[-1]:.3f}) in {time.perf_counter() - t0:.0f} s; {_moves_summary(moves)}; "
                      f"ended: {stop}", flush=True)
    return [results[k] for k in range(len(jobs))]


def _episode_task(setup: EvalSetup, job: tuple[str, str, int]) -> EpisodeResult:
    """One episode in a Ray worker process: `run_jobs` of that job, torch on the worker's one CPU."""
    import torch

    torch.set_num_threads(1)
    return run_jobs(setup, [job])[0]


def run_jobs_in_parallel(setup: EvalSetup, jobs: list[tuple[str, str, int]], workers: int,
                         ray_address: str | None = None) -> list[EpisodeResult]:
    """`run_jobs` with every episode a Ray task (one CPU each, at most `workers` at a time; retried if its
    process dies: an episode depends on its set, method and cloth only), on an embedded Ray or the cluster at
    `ray_address` (or RAY_ADDRESS); results in the jobs' order, as `run_jobs` gives them in one process. One
    worker and no cluster: `run_jobs` in this process."""
    from qdp_policy.tools.ray_runtime import cluster_address, ray_session

    if workers < 1:
        raise ValueError(f"workers must be 1 or more, got {workers}")
    workers = min(workers, len(jobs))
    if workers <= 1 and not cluster_address(ray_address):
        return run_jobs(setup, jobs)
    import ray

    results: list[EpisodeResult | None] = [None] * len(jobs)
    with ray_session(ray_address, workers=workers):
        task = ray.remote(num_cpus=1, max_retries=EPISODE_RETRIES)(_episode_task)
        setup_ref = ray.put(setup)
        waiting, running = list(enumerate(jobs)), {}
        while waiting or running:
            while waiting and len(running) < workers:
                k, job = waiting.pop(0)
                running[task.remote(setup_ref, job)] = k
            done, _ = ray.wait(list(running), num_returns=1, timeout=EPISODE_WAIT_S)
            if not done:
                raise RuntimeError(f"no evaluation episode finished in {EPISODE_WAIT_S:.0f} s")
            for future in done:
                results[running.pop(future)] = ray.get(future)
    return results  # type: ignore[return-value]


EPISODE_RETRIES = 2
"""Times an episode is run again when its worker process dies (the same episode: it is deterministic)."""
EPISODE_WAIT_S = 3600.0
"""Longest wait for any running episode to finish (an arm episode takes minutes)."""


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
        valued = [_parse_method(text) for text in methods if _parse_method(text)[1] in ("qdp", "fixed")]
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
            _label, kind, path, value = _parse_method(text)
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
