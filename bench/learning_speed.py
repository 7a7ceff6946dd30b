"""Training speed on Ray: environment steps per hour against the number of actors (embedded Ray, and 1 + 1 on a
2-node cluster in a private network namespace), beside the environment alone in the same run; Ray's overhead
per step; the training loop with its learner (steps per hour, the learner's update rate, updates done against
asked); the network costs; and, on paper, the hours the paper's 40 000 steps take on 2 to 256 cores. Prints
markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/learning_speed.py [--quick] [--physics NAME ...] [--loop-steps N] [--no-cluster]
                                             [--skip-networks | --networks-only]

`--quick` measures fewer steps and repeats (3 per environment row, 16 per loop row with a batch of 8), the
coarsest physics on Ray and the default physics alone (for the on-paper table), and the paper-sized update once;
the full run measures every physics alone and on Ray, 64 steps per loop row with the configured batch.

- Environment alone: EnvWorker (qdp_policy.tools.actor) stepped in this process, no Ray: P-n-P primitives at
  their physical durations with random actions chosen by the policy code, the fast gripper, crumpled cloths,
  episode resets and rendering included. Physics: training (config/train.yaml: 12 x 12, dt 2.5 ms), coarse
  (10 x 10, dt 3.2 ms), coarsest (8 x 8, dt 4 ms, the shipped recipe's) and default (config/sim.yaml: 16 x 16,
  dt 2 ms).
- Ray actors: the same EnvWorker as 1 and 2 actors of an embedded Ray, one call in flight each, the driver only
  collecting. Ray's overhead per step is the time an actor waits between returning one step and starting the
  next (the result's transport, the driver's handling, the next call's transport), against the step's wall time.
- Training loop: qdp_policy.tools.loop.run_training itself (actors, learner, replay, weight pushes) with 1 and 2
  actors embedded, and with 1 + 1 actors on the namespace cluster (one CPU per node; the driver in the same
  namespace), at LOOP_UPDATES updates per step asked (a rate the learner sustains, so updates are not the
  bottleneck). Rates are taken over the steps after a one-batch warm-up, from the times results reach the driver.
- Network: one update of batch 32 and a 13-rotation greedy decision on one core (torch threads = 1), the
  CPU-sized default network and the paper/ASR-sized one; layouts and bf16 against their baselines; MVP.
- On paper: hours for 40 000 steps = 40 000 / (actors x measured steps per hour per actor), one actor per core,
  capped by the learner: at `updates_per_env_step` asked it takes at most 3 600 000 / (update ms x updates per
  step) steps an hour.
Targets: Ray's overhead per step < 2 % of the step; the loop per actor >= 90 % of the environment alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from qdp_policy.core.train_config import TrainConfig, load_train_config

from report import table

# name -> (grid per edge, time step [s], grasp radius [m]); None = config/train.yaml's own
COARSE = (10, 0.0032, 0.055)  # 7.2 cm between vertices of a 0.65 m cloth: the radius grows with the spacing
COARSEST = (8, 0.004, 0.07)  # 9.3 cm between vertices; 4 ms is the stability limit's longest step on 8 x 8
PHYSICS = {"training": None, "coarse": COARSE, "coarsest": COARSEST, "default": "sim.yaml"}
QUICK_PHYSICS = ("coarsest", "default")
RAY_PHYSICS = ("coarsest",)
"""The physics the Ray rows measure with --quick (the shipped recipe's); the full run measures every one."""
BF16 = "default (CPU), sdqn.precision bf16"
LOOP_UPDATES = 1.0
"""Updates per env step asked in the loop rows: what the learner sustains beside two actors on two cores."""
PAPER_STEPS = 40_000
CORES = (2, 16, 64, 256)
OVERHEAD_TARGET = 0.02
LOOP_TARGET = 0.90


@dataclasses.dataclass(frozen=True)
class Plan:
    """What one run measures: the environment-alone physics, the physics of the Ray and loop rows, steps per
    environment row and per actor, timing repeats (the paper-sized network's apart), steps per loop row, and
    whether the namespace-cluster row runs."""

    physics: tuple[str, ...]
    ray_physics: tuple[str, ...]
    env_steps: int
    repeats: int
    paper_repeats: int
    loop_steps: int
    cluster: bool


def plan(quick: bool, physics: list[str] | None, loop_steps: int | None, cluster: bool = True) -> Plan:
    """The full run: every physics given (default all), alone and on Ray. `quick`: the coarsest and default
    physics alone unless others are given, and of those the coarsest on Ray."""
    chosen = tuple(physics) if physics else (QUICK_PHYSICS if quick else tuple(PHYSICS))
    on_ray = tuple(p for p in chosen if p in RAY_PHYSICS) if quick else chosen
    return Plan(chosen, on_ray, 3 if quick else 12, 2 if quick else 5, 1 if quick else 5,
                loop_steps if loop_steps is not None else (16 if quick else 64), cluster)


def physics_variant(cfg: TrainConfig, name: str) -> TrainConfig:
    """`cfg` with its training-time physics overrides replaced by the variant `name`."""
    from qdp_franka_sim.core.load import load_sim_config
    from qdp_policy.core.train_config import SimOverrides

    spec = PHYSICS[name]
    if spec is None:
        return cfg
    if spec == "sim.yaml":
        base = load_sim_config()
        spec = (base.physics.grid_per_edge, base.physics.time_step_s, base.gripper.grasp_radius_m)
    grid, dt, radius = spec
    return dataclasses.replace(cfg, sim=SimOverrides(grid_per_edge=grid, time_step_s=dt, grasp_radius_m=radius))


def _worker(cfg: TrainConfig, seed: int):
    from qdp_policy.tools.actor import EnvWorker

    return EnvWorker(0, cfg.to_dict(), None, [seed])


def env_alone(cfg: TrainConfig, steps: int) -> dict[str, float]:
    """EnvWorker stepped in this process (no Ray): steps per hour, wall s and sim s per step."""
    torch.set_num_threads(1)
    worker = _worker(cfg, 100)
    weights = [worker.net.state_dict()]
    walls, sims = [], []
    try:
        t0 = time.perf_counter()
        while len(walls) < steps:
            msg = worker.step(weights, 0, 1.0)
            if msg["kind"] == "transition":
                walls.append(msg["step_s"])
                sims.append(msg["sim_s"])
        wall = time.perf_counter() - t0
    finally:
        worker.close()
    return {"rate": steps / wall * 3600, "step_s": float(np.mean(walls)), "sim_s": float(np.mean(sims))}


def ray_env_rate(cfg: TrainConfig, actors: int, steps: int) -> dict[str, float]:
    """`actors` EnvWorker actors on an embedded Ray, one call in flight each, `steps` transitions per actor:
    steps per hour summed, and per step the actor's wall time and its wait between calls (Ray's overhead)."""
    import ray

    from qdp_policy.tools.actor import remote_env_worker
    from qdp_policy.tools.ray_runtime import ray_session

    with ray_session(None, workers=actors):
        cls = remote_env_worker()
        handles = [cls.remote(w, cfg.to_dict(), None, [100 + w]) for w in range(actors)]
        ray.get([h.where.remote() for h in handles])
        weights = [ray.put(_worker_state(cfg))]
        done = [0] * actors
        walls, idles = [], []
        t0 = time.perf_counter()
        pending = {h.step.remote(weights, 0, 1.0): w for w, h in enumerate(handles)}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=3600)
            for future in ready:
                w = pending.pop(future)
                msg = ray.get(future)
                if msg["kind"] == "transition":
                    done[w] += 1
                    walls.append(msg["step_s"])
                    if done[w] > 1:
                        idles.append(msg["idle_s"])
                if done[w] < steps:
                    pending[handles[w].step.remote(weights, 0, 1.0)] = w
        wall = time.perf_counter() - t0
    return {"rate": sum(done) / wall * 3600, "step_s": float(np.mean(walls)),
            "idle_s": float(np.mean(idles)) if idles else float("nan")}


def _worker_state(cfg: TrainConfig) -> dict:
    from qdp_policy.core.nets import QdpNet

    return QdpNet(cfg.net).state_dict()


def loop_config(cfg: TrainConfig, actors: int, steps: int) -> TrainConfig:
    """The loop rows' config: `actors` workers, `steps` in all, a one-batch warm-up, LOOP_UPDATES asked."""
    return dataclasses.replace(cfg, total_env_steps=steps, workers=actors, warmup_env_steps=cfg.sdqn.batch_size,
                               checkpoint_every_env_steps=10 * steps, updates_per_env_step=LOOP_UPDATES)


def loop_rate(cfg: TrainConfig, ray_address: str | None = None) -> dict[str, float]:
    """run_training itself: steps per hour after the warm-up, updates done per step asked, updates per second."""
    from qdp_policy.tools.loop import run_training

    arrivals: list[float] = []
    with tempfile.TemporaryDirectory(prefix="qdp_bench_train_") as tmp:
        result = run_training(cfg, Path(tmp) / "run", ray_address=ray_address,
                              on_result=lambda w, m: arrivals.append(time.perf_counter())
                              if m["kind"] == "transition" else None)
    warm = cfg.warmup_env_steps
    measured = arrivals[warm - 1:]
    span = measured[-1] - measured[0] if len(measured) > 1 else float("nan")
    c = result.counters
    return {"rate": (len(measured) - 1) / span * 3600, "done_per_asked": c.updates /
            max(1.0, (c.env_steps - warm) * cfg.updates_per_env_step), "updates_per_s": c.updates / span,
            "measured": len(measured) - 1, "nodes": len(result.env_steps_by_node)}


def cluster_loop_rate(cfg: TrainConfig) -> dict[str, float] | str:
    """loop_rate with 1 + 1 actors on a 2-node cluster in a private network namespace (this script again, as
    the driver inside it), or why it could not run."""
    from qdp_policy.tools.local_cluster import namespace_available, run_in_namespace_cluster

    why = namespace_available()
    if why:
        return why
    out = run_in_namespace_cluster([sys.executable, __file__, "--cluster-driver", json.dumps(cfg.to_dict())],
                                   timeout_s=3600)
    if out.returncode != 0:
        return f"the cluster run failed: {out.stderr.strip().splitlines()[-1:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def _cluster_driver(cfg_json: str) -> None:
    from qdp_common.config import dataclass_from_dict

    cfg = dataclass_from_dict(TrainConfig, json.loads(cfg_json), "bench train config")
    print(json.dumps(loop_rate(cfg)))  # RAY_ADDRESS names the namespace cluster's head


def _ms_per_call(call, repeats: int) -> float:
    """Mean wall time of `call()` in ms over `repeats` calls, after one untimed warm-up call."""
    call()
    t0 = time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.perf_counter() - t0) / repeats * 1000


def network_costs(cfg, repeats: int, channels_last: bool = True, stem_maps: bool = True,
                  precision: str = "fp32") -> tuple[float, float, int]:
    """(update ms, 13-rotation inference ms, parameter count) on one thread; the learner in the layout and
    `sdqn.precision` given and reading its Q-values off the stem maps or the up-sampled ones, the inference on a
    copy in the default layout (float32), as the policy runs it."""
    from qdp_policy.core.nets import QdpNet, parameter_count
    from qdp_policy.core.replay import Batch
    from qdp_policy.core.sdqn import SdqnLearner, greedy

    torch.set_num_threads(1)
    learner = SdqnLearner(cfg, dataclasses.replace(TrainConfig().sdqn, precision=precision), torch.device("cpu"),
                          channels_last=channels_last, stem_maps=stem_maps)
    d, b = cfg.image_side_px, 32
    rng = np.random.default_rng(0)
    masks = np.ones((b, d, d), bool)
    batch = Batch(rng.random((b, d, d), dtype=np.float32), rng.integers(0, d, (b, 2)), rng.integers(0, d, (b, 2)),
                  rng.integers(0, cfg.num_theta, b), rng.random(b, dtype=np.float32),
                  rng.random((b, d, d), dtype=np.float32), masks, masks, np.zeros(b, np.float32))
    update_ms = _ms_per_call(lambda: learner.update(batch), repeats)
    images = torch.rand(13, 1, d, d)
    m = torch.ones(13, d, d, dtype=torch.bool)
    net = QdpNet(cfg).eval()
    net.load_state_dict(learner.net.state_dict())
    with torch.no_grad():
        infer_ms = _ms_per_call(lambda: greedy(net, images, m, m), repeats)
    return update_ms, infer_ms, parameter_count(learner.net)


def mvp_update_ms(cfg, repeats: int, channels_last: bool, precision: str = "fp32") -> float:
    """One MVP update (batch 32: its target warps `target_transforms` copies of each s') on one thread."""
    from qdp_policy.core.mvp import MvpLearner

    torch.set_num_threads(1)
    sd = TrainConfig().sdqn
    learner = MvpLearner(cfg, sd.gamma, sd.learning_rate, sd.reward_scale, sd.target_update_every,
                         torch.device("cpu"), channels_last=channels_last, precision=precision)
    d, b = cfg.image_side_px, 32
    rng = np.random.default_rng(0)
    batch = mvp_batch(rng, b, d)
    return _ms_per_call(lambda: learner.update(batch), repeats)


def mvp_batch(rng: np.random.Generator, b: int, d: int):
    """A random batch of `b` MVP transitions on (d, d) images, drawn in the order its fields are listed."""
    from qdp_policy.core.replay import Batch

    gray, pick = rng.random((b, d, d), dtype=np.float32), rng.integers(0, d, (b, 2))
    reward = rng.random(b, dtype=np.float32)
    zeros = np.zeros((b, 2), np.int64)
    masks = np.ones((b, d, d), bool)
    return Batch(gray, pick, zeros, zeros[:, 0], reward, rng.random((b, d, d), dtype=np.float32), masks, masks,
                 np.zeros(b, np.float32))


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--cluster-driver":
        _cluster_driver(sys.argv[2])
        return
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="a few minutes: fewer steps and repeats, the coarsest physics on Ray, the default alone")
    parser.add_argument("--physics", nargs="+", choices=list(PHYSICS), default=None,
                        help=f"only these physics (default: all; with --quick {' and '.join(QUICK_PHYSICS)})")
    parser.add_argument("--loop-steps", type=int, default=None,
                        help="environment steps per training-loop row (default 16 with --quick, else 64); the "
                             "first batch-size steps are the warm-up, not measured")
    parser.add_argument("--no-cluster", action="store_true", help="leave out the 2-node namespace-cluster row")
    only = parser.add_mutually_exclusive_group()
    only.add_argument("--skip-networks", action="store_true", help="leave out the network-cost tables")
    only.add_argument("--networks-only", action="store_true",
                      help="only the network-cost tables (no environment, no training loop)")
    args = parser.parse_args()
    cfg = load_train_config()
    run = plan(args.quick, args.physics, args.loop_steps, not args.no_cluster)
    results, mvp_ms = ({}, {}) if args.skip_networks else network_tables(cfg, run.repeats, run.paper_repeats)
    if args.networks_only:
        print("RESULT " + " ".join(f"{k}={v}" for k, v in result_fields({}, results, mvp_ms).items()))
        return
    quick_loop = dataclasses.replace(cfg, sdqn=dataclasses.replace(cfg.sdqn, batch_size=8)) if args.quick else cfg
    if run.loop_steps < quick_loop.sdqn.batch_size + 4:
        parser.error(f"--loop-steps must be at least {quick_loop.sdqn.batch_size + 4}, got {run.loop_steps}")
    rates: dict = {}
    rows = []
    for name in run.physics:
        variant = physics_variant(cfg, name)
        grid, dt = variant.sim.grid_per_edge, variant.sim.time_step_s
        alone = rates[(name, "alone")] = env_alone(variant, run.env_steps)
        rows.append([f"{name}", f"{grid} x {grid}", f"{dt * 1000:g}", "alone (no Ray)", "1",
                     f"{alone['step_s']:.2f}", "-", "-", f"{alone['rate']:.0f}", f"{alone['rate']:.0f}", "-"])
        if name not in run.ray_physics:
            continue
        for actors in (1, 2):
            r = rates[(name, "ray", actors)] = ray_env_rate(variant, actors, run.env_steps)
            rows.append([f"{name}", f"{grid} x {grid}", f"{dt * 1000:g}", "Ray actors, embedded", str(actors),
                         f"{r['step_s']:.2f}", f"{r['idle_s'] * 1000:.1f}", f"{r['idle_s'] / r['step_s'] * 100:.2f} %",
                         f"{r['rate']:.0f}", f"{r['rate'] / actors:.0f}",
                         f"{r['rate'] / actors / alone['rate'] * 100:.0f} %"])
    table(f"Environment steps per hour, environment only (P-n-P, fast gripper, random actions, {run.env_steps} steps "
          f"per actor); Ray's overhead = an actor's wait between steps (target < {OVERHEAD_TARGET:.0%} of the step)",
          ["physics", "grid", "dt [ms]", "how", "actors", "wall s / step", "Ray overhead [ms/step]",
           "overhead / step", "steps / h", "steps / h / actor", "vs alone"], rows)
    loop_rows = []
    for name in run.ray_physics:
        variant = physics_variant(quick_loop, name)
        alone = rates[(name, "alone")]
        setups = [(1, "embedded", None), (2, "embedded", None)] + ([(2, "1 + 1, 2-node cluster", "cluster")]
                                                                   if run.cluster else [])
        for actors, where, cluster in setups:
            cfg_loop = loop_config(variant, actors, run.loop_steps)
            r = cluster_loop_rate(cfg_loop) if cluster else loop_rate(cfg_loop)
            if isinstance(r, str):
                loop_rows.append([name, where, str(actors), "-", "-", "-", "-", "-", r])
                continue
            rates[(name, "loop", where, actors)] = r
            loop_rows.append([name, where, str(actors), f"{LOOP_UPDATES:g}", f"{r['done_per_asked']:.2f}",
                              f"{r['updates_per_s']:.2f}", f"{r['rate']:.0f}", f"{r['rate'] / actors:.0f}",
                              f"{r['rate'] / actors / alone['rate'] * 100:.0f} %"])
    table(f"The training loop (run_training: actors + learner in the driver, {run.loop_steps} steps, rates after a "
          f"{quick_loop.sdqn.batch_size}-step warm-up, batch {quick_loop.sdqn.batch_size}; target >= "
          f"{LOOP_TARGET:.0%} of the environment alone per actor)",
          ["physics", "Ray", "actors", "updates / step asked", "done / asked", "updates / s", "steps / h",
           "steps / h / actor", "vs alone, per actor"], loop_rows)
    paper_table(cfg, rates, results)
    print("RESULT " + " ".join(f"{k}={v}" for k, v in result_fields(rates, results, mvp_ms).items()))


def paper_hours(rate_per_actor: float, cores: int, update_ms: float, updates_per_step: float) -> tuple[float, bool]:
    """(hours for PAPER_STEPS on `cores` actors at `rate_per_actor` steps/h, whether the learner is the limit):
    the learner takes at most 3 600 000 / (update_ms x updates_per_step) steps an hour."""
    actors_rate = rate_per_actor * cores
    learner_rate = 3.6e6 / (update_ms * updates_per_step) if update_ms > 0 and updates_per_step > 0 else float("inf")
    rate = min(actors_rate, learner_rate)
    return PAPER_STEPS / rate, learner_rate < actors_rate


def paper_table(cfg: TrainConfig, rates: dict, results: dict) -> None:
    """Hours for the paper's 40 000 steps from the measured per-actor rates (Ray actors where measured, else the
    environment alone), one actor per core, with the learner's measured update at `updates_per_env_step`."""
    if not results:
        return
    update_ms = results["default (CPU)"][0]
    asked = cfg.updates_per_env_step
    rows = []
    for name in ("coarsest", "default"):
        if (name, "alone") not in rates:
            continue
        ray_row = rates.get((name, "ray", 2))
        per_actor = ray_row["rate"] / 2 if ray_row else rates[(name, "alone")]["rate"]
        cells = []
        for cores in CORES:
            hours, learner_bound = paper_hours(per_actor, cores, update_ms, asked)
            cells.append(f"{hours:.1f}" + (" (learner)" if learner_bound else ""))
        saturate = 3.6e6 / (update_ms * asked) / per_actor
        rows.append([name, f"{per_actor:.0f}", *cells, f"{saturate:.1f}"])
    table(f"On paper: hours for the paper's {PAPER_STEPS} env steps, one actor per core, the learner at "
          f"{asked:g} updates per step ({update_ms:.0f} ms an update, CPU-sized network, one core); "
          "'(learner)': the learner, not the actors, sets the pace",
          ["physics", "steps / h / actor", *[f"{c} cores [h]" for c in CORES], "actors one learner keeps up with"],
          rows)


def network_tables(cfg: TrainConfig, repeats: int, paper_repeats: int) -> tuple[dict, dict]:
    """Print the SDQN and MVP network-cost tables; ({label: (update ms, inference ms)}, {channels_last: MVP ms}).
    The paper-sized network is timed over `paper_repeats` calls, every other one over `repeats`."""
    from qdp_policy.core.nets import NetConfig

    net_rows, results = [], {}
    precision = cfg.sdqn.precision
    for label, net_cfg, layout, stem, prec in (
            ("default (CPU)", cfg.net, True, True, precision),
            (BF16 if precision == "fp32" else "default (CPU), baseline: fp32", cfg.net, True, True,
             "bf16" if precision == "fp32" else "fp32"),
            ("default (CPU), baseline: full-size maps", cfg.net, True, False, precision),
            ("default (CPU), baseline: contiguous", cfg.net, False, True, precision),
            ("paper/ASR-sized", NetConfig.paper(cfg.net.num_theta), True, True, precision)):
        reps = paper_repeats if label == "paper/ASR-sized" else repeats
        update_ms, infer_ms, params = network_costs(net_cfg, reps, channels_last=layout, stem_maps=stem,
                                                    precision=prec)
        results[label] = (update_ms, infer_ms)
        net_rows.append([label, f"{net_cfg.channels}", str(net_cfg.stem_stride), f"{params / 1e6:.2f} M",
                         "channels-last" if layout else "contiguous", "stem" if stem else "up-sampled", prec,
                         f"{update_ms:.0f}", f"{infer_ms:.0f}"])
    table(f"SDQN network cost, one core (torch threads = 1); the learners train channels-last on the stem maps in "
          f"{precision} (sdqn.precision); inference is float32",
          ["network", "channels", "stem stride", "params", "learner layout", "Q1, Q2 read off", "learner precision",
           "update b32 [ms]", "13-rot inference [ms]"], net_rows)
    mvp_ms = {key: mvp_update_ms(cfg.mvp, repeats, *key) for key in ((True, "fp32"), (False, "fp32"), (True, "bf16"))}
    base = mvp_ms[(False, "fp32")]
    table(f"MVP update (batch 32, its target over {cfg.mvp.target_transforms} of the {len(cfg.mvp.transforms)} "
          "warped copies of each s'), one core",
          ["learner layout", "learner precision", "update b32 [ms]", "vs contiguous fp32"],
          [["channels-last", "fp32", f"{mvp_ms[(True, 'fp32')]:.0f}", f"{base / mvp_ms[(True, 'fp32')]:.2f}x faster"],
           ["channels-last", "bf16", f"{mvp_ms[(True, 'bf16')]:.0f}", f"{base / mvp_ms[(True, 'bf16')]:.2f}x faster"],
           ["contiguous (baseline)", "fp32", f"{base:.0f}", "-"]])
    return results, mvp_ms


def result_fields(rates: dict, results: dict, mvp_ms: dict) -> dict[str, str]:
    """The RESULT line's key=value pairs, for what this run measured (`--physics`, `--skip-networks` leave
    some out)."""
    out: dict[str, str] = {}
    for name in ("coarsest", "training", "coarse", "default"):
        if (name, "alone") in rates:
            out[f"{name}_env_alone_steps_per_hour"] = f"{rates[(name, 'alone')]['rate']:.0f}"
        for actors in (1, 2):
            r = rates.get((name, "ray", actors))
            if r:
                out[f"{name}_ray{actors}_steps_per_hour"] = f"{r['rate']:.0f}"
                out[f"{name}_ray{actors}_overhead_pct"] = f"{r['idle_s'] / r['step_s'] * 100:.2f}"
        for where, key in (("embedded", "loop"), ("1 + 1, 2-node cluster", "cluster_loop")):
            for actors in (1, 2):
                r = rates.get((name, "loop", where, actors))
                if r:
                    alone = rates[(name, "alone")]["rate"]
                    out[f"{name}_{key}{actors}_steps_per_hour"] = f"{r['rate']:.0f}"
                    out[f"{name}_{key}{actors}_vs_alone_pct"] = f"{r['rate'] / actors / alone * 100:.0f}"
                    out[f"{name}_{key}{actors}_updates_done_per_asked"] = f"{r['done_per_asked']:.2f}"
    if results:
        out["update_ms"] = f"{results['default (CPU)'][0]:.0f}"
        out["update_ms_full_maps"] = f"{results['default (CPU), baseline: full-size maps'][0]:.0f}"
        out["update_ms_contiguous"] = f"{results['default (CPU), baseline: contiguous'][0]:.0f}"
        if BF16 in results:
            out["update_ms_bf16"] = f"{results[BF16][0]:.0f}"
        out["paper_update_ms"] = f"{results['paper/ASR-sized'][0]:.0f}"
        out["mvp_update_ms"] = f"{mvp_ms[(True, 'fp32')]:.0f}"
        out["mvp_update_ms_bf16"] = f"{mvp_ms[(True, 'bf16')]:.0f}"
        out["mvp_update_ms_contiguous"] = f"{mvp_ms[(False, 'fp32')]:.0f}"
        out["inference13_ms"] = f"{results['default (CPU)'][1]:.0f}"
    return out


if __name__ == "__main__":
    main()
