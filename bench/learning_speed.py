"""Training speed: environment steps per hour (one and two worker processes, and the whole training loop with
its learner), one SDQN update and the 13-rotation inference, each against a baseline in the same run. Prints
markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/learning_speed.py [--quick] [--physics NAME ...] [--loop-steps N]
                                             [--skip-networks | --networks-only]

`--quick` (a few minutes) measures fewer steps and repeats, the environment at the training and coarsest physics
only, one training-loop row (the coarsest physics at the updates asked, the shipped recipe's) and the paper-sized
update once; the full run measures every row. `--physics coarsest --skip-networks --loop-steps 136` is the
same-machine A/B of the shipped recipe's loop at 4 updates per step asked against 2, 104 steps measured each
(about 12 minutes on a 2-core machine).

- Environment steps: P-n-P primitives at their physical durations (transfer 10 s) with random actions
  chosen by the policy code (observation, rotation, action -> goal), the fast gripper, crumpled cloths,
  including the episode resets (crumpling) and rendering. Training physics (config/train.yaml: 12 x 12 grid,
  dt 2.5 ms) against coarser physics (10 x 10, dt 3.2 ms and 8 x 8, dt 4 ms: the longest steps the stability
  limit allows on those grids) and the default physics of config/sim.yaml (16 x 16, dt 2 ms). Two workers run as two
  processes at once, as in training; the rate is their sum.
- Training loop: `qdp_policy.train.train` itself (two workers, the learner at updates_per_env_step
  updates per step, replay, weight pushes; the coarsest physics also at 2 updates per step, what its learner
  sustains beside two workers: the table shows the updates per step asked and done), its rate taken from the TensorBoard wall times of the
  environment steps after a one-batch warm-up (start-up and the learner-free warm-up excluded). This is the
  figure the target is about: network updates included.
- Network: one update of batch 32 (target chain on s', online forward, backward, Adam) and a 13-rotation
  greedy decision on one core (torch threads = 1), for the CPU-sized default network and the paper/ASR-sized
  one (32-512 channels at full resolution) as the baseline; the default network's learner also in the
  default (contiguous) memory layout, the baseline for the channels-last layout the learners train in; and
  one MVP update in both layouts; and the learners in bfloat16 (`sdqn.precision` bf16) against float32.
Targets: >= 1800 env steps per hour per core; update <= 250 ms; 13-rotation inference <= 100 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import time

import numpy as np
import torch

from report import table

from qdp_policy.core.train_config import TrainConfig, load_train_config


# name -> (grid per edge, time step [s], grasp radius [m]); None = config/train.yaml's own
COARSE = (10, 0.0032, 0.055)  # 7.2 cm between vertices of a 0.65 m cloth: the radius grows with the spacing
COARSEST = (8, 0.004, 0.07)  # 9.3 cm between vertices; 4 ms is the stability limit's longest step on 8 x 8
PHYSICS = {"training": None, "coarse": COARSE, "coarsest": COARSEST, "default": "sim.yaml"}
LEARNER_BOUND_UPDATES = 2.0
"""Updates per env step the learner sustained beside two workers at the coarsest physics (2.3 of 4 asked, measured on a 2-core machine)."""
QUICK_PHYSICS = ("training", "coarsest")
BF16 = "default (CPU), sdqn.precision bf16"


@dataclasses.dataclass(frozen=True)
class Plan:
    """What one run measures: the physics of the environment table, the (physics, updates asked) training-loop
    rows, environment steps per worker, timing repeats (the paper-sized network's apart: 31.6 s an update on
    a 2-core CPU machine) and environment steps per training-loop row."""

    physics: tuple[str, ...]
    loops: tuple[tuple[str, float], ...]
    env_steps: int
    repeats: int
    paper_repeats: int
    loop_steps: int


def plan(quick: bool, physics: list[str] | None, loop_steps: int | None, asked: float) -> Plan:
    """The full run: every physics given (default all), four loop rows (training, coarse and coarsest physics at
    `asked` updates per step, the coarsest also at LEARNER_BOUND_UPDATES). `quick`: the training and coarsest
    physics unless others are given, and one loop row, the coarsest physics given at `asked`."""
    chosen = tuple(physics) if physics else (QUICK_PHYSICS if quick else tuple(PHYSICS))
    loops = [(name, asked) for name in ("training", "coarse", "coarsest")] + [("coarsest", LEARNER_BOUND_UPDATES)]
    loops = [(name, ratio) for name, ratio in loops if name in chosen]
    if quick:
        loops = [max((row for row in loops if row[1] == asked), key=lambda row: list(PHYSICS).index(row[0]))] \
            if loops else []
    return Plan(chosen, tuple(loops), 4 if quick else 20, 2 if quick else 5, 1 if quick else 5,
                loop_steps if loop_steps is not None else (48 if quick else 96))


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


def _env_worker(cfg_dict: dict, steps: int, seed: int, out: mp.Queue) -> None:
    from qdp_common.config import dataclass_from_dict
    from qdp_policy.core.env import ClothEnv, EpisodeFailed
    from qdp_policy.core.nets import QdpNet
    from qdp_policy.core.policy import QdpPolicy

    torch.set_num_threads(1)
    cfg = dataclass_from_dict(TrainConfig, cfg_dict, "train config")
    sim = cfg.sim_config()
    prims = cfg.primitives()
    policy = QdpPolicy(QdpNet(cfg.net), cfg.action.spec(prims), torch.device("cpu"))
    rng = np.random.default_rng(seed)
    done, sim_s, start = 0, 0.0, time.perf_counter()
    with ClothEnv(sim, prims, cfg.net.image_side_px, cfg.episode_steps) as env:
        obs = env.reset(rng)
        while done < steps:
            if env.done:
                obs = env.reset(rng)
            action = policy.act(obs, rng, epsilon=1.0)
            try:
                obs, _r, info = env.step(action.goal)
            except EpisodeFailed:
                obs = env.reset(rng)
                continue
            done += 1
            sim_s += info.sim_s
    out.put((done, time.perf_counter() - start, sim_s))


def env_rate(cfg: TrainConfig, workers: int, steps: int) -> tuple[float, float]:
    """(env steps per hour summed over `workers` processes, mean sim seconds per step)."""
    ctx = mp.get_context("spawn")
    q: mp.Queue = ctx.Queue()
    procs = [ctx.Process(target=_env_worker, args=(cfg.to_dict(), steps, 100 + w, q)) for w in range(workers)]
    for p in procs:
        p.start()
    results = [q.get(timeout=3600) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    rate = sum(n / wall for n, wall, _ in results) * 3600
    return rate, sum(s for _, _, s in results) / sum(n for n, _, _ in results)


def training_loop_rate(cfg: TrainConfig, workers: int, steps: int) -> tuple[float, float, int]:
    """(env steps per hour of the real training loop, updates per env step it managed, steps measured).

    Runs `train` in a temporary run directory. Updates start once the replay holds one batch (the warm-up is
    set to the batch size); the rate is taken over the steps after that, between their TensorBoard wall
    times, so neither process start-up nor the learner-free warm-up is counted.
    """
    import contextlib
    import io
    import tempfile
    from pathlib import Path

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from qdp_policy.core.checkpoint import load_checkpoint
    from qdp_policy.train import train

    warmup = cfg.sdqn.batch_size
    if steps < warmup + 8:
        raise ValueError(f"the training loop needs more than {warmup + 8} steps to measure updates, got {steps}")
    cfg = dataclasses.replace(cfg, total_env_steps=steps, workers=workers, warmup_env_steps=warmup,
                              checkpoint_every_env_steps=10 * steps)
    with tempfile.TemporaryDirectory(prefix="qdp_bench_train_") as tmp:
        run = Path(tmp) / "run"
        with contextlib.redirect_stdout(io.StringIO()):
            ckpt = train(cfg, run)
        counters = load_checkpoint(ckpt)["counters"]
        acc = EventAccumulator(str(run / "tb"), size_guidance={"scalars": 0})
        acc.Reload()
        walls = [e.wall_time for e in sorted(acc.Scalars("env/epsilon"), key=lambda e: e.step)][warmup - 1:]
    measured = len(walls) - 1
    rate = measured / (walls[-1] - walls[0]) * 3600
    return rate, counters["updates"] / max(1, counters["env_steps"] - warmup), measured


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
                  rng.integers(0, cfg.num_theta, b), rng.random(b, dtype=np.float32), rng.random((b, d, d), dtype=np.float32),
                  masks, masks, np.zeros(b, np.float32))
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
    args = (rng.random((b, d, d), dtype=np.float32), rng.integers(0, d, (b, 2)), rng.random(b, dtype=np.float32),
            rng.random((b, d, d), dtype=np.float32), np.ones((b, d, d), bool), np.zeros(b, np.float32))
    return _ms_per_call(lambda: learner.update(*args), repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="a few minutes: fewer steps and repeats, the training and coarsest physics, one "
                             "training-loop row (the full run: about 21 minutes on a 2-core machine)")
    parser.add_argument("--physics", nargs="+", choices=list(PHYSICS), default=None,
                        help="only these physics in the environment and training-loop tables (default: all; "
                             f"with --quick {' and '.join(QUICK_PHYSICS)})")
    parser.add_argument("--loop-steps", type=int, default=None,
                        help="environment steps per training-loop row (default 48 with --quick, else 96); the "
                             "first batch-size steps are the warm-up, not measured")
    only = parser.add_mutually_exclusive_group()
    only.add_argument("--skip-networks", action="store_true", help="leave out the network-cost tables")
    only.add_argument("--networks-only", action="store_true",
                      help="only the network-cost tables (no environment, no training loop)")
    args = parser.parse_args()
    cfg = load_train_config()
    asked = cfg.updates_per_env_step
    run = plan(args.quick, args.physics, args.loop_steps, asked)
    steps, loop_steps = run.env_steps, run.loop_steps
    if loop_steps < cfg.sdqn.batch_size + 8:
        parser.error(f"--loop-steps must be at least {cfg.sdqn.batch_size + 8} (a {cfg.sdqn.batch_size}-step "
                     f"warm-up, then steps to measure), got {loop_steps}")
    results, mvp_ms = ({}, {}) if args.skip_networks else network_tables(cfg, run.repeats, run.paper_repeats)
    if args.networks_only:
        print("RESULT " + " ".join(f"{k}={v}" for k, v in result_fields({}, results, mvp_ms, asked).items()))
        return

    env_rows, rates = [], {}
    for name in run.physics:
        variant = physics_variant(cfg, name)
        grid, dt = variant.sim.grid_per_edge, variant.sim.time_step_s
        for workers in (1, 2):
            rate, sim_per_step = env_rate(variant, workers, steps)
            rates[(name, workers)] = rate
            env_rows.append([f"{name} physics", f"{grid} x {grid}", f"{dt * 1000:g}", str(workers),
                             f"{sim_per_step:.1f}", f"{rate:.0f}", f"{rate / workers:.0f}"])
    table(f"Environment steps per hour (P-n-P, fast gripper, random actions, {steps} steps per worker)",
          ["physics", "grid", "dt [ms]", "workers", "sim s / step", "steps / h", "steps / h / worker"], env_rows)

    loop_rows = []
    measured = 0
    for name, ratio in run.loops:
        variant = dataclasses.replace(physics_variant(cfg, name), updates_per_env_step=ratio)
        rate, ups, measured = training_loop_rate(variant, 2, loop_steps)
        rates[(name, "loop", ratio)] = rate
        env_only = rates[(name, 2)]
        loop_rows.append([f"{name} physics", f"{variant.sim.grid_per_edge} x {variant.sim.grid_per_edge}",
                          f"{variant.sim.time_step_s * 1000:g}", f"{ratio:g}", f"{ups:.2f}",
                          f"{rate:.0f}", f"{rate / 2:.0f}", f"{env_only:.0f}", f"{(rate / env_only - 1) * 100:+.0f} %"])
    table(f"The training loop (qdp_train: 2 workers + learner on 2 cores, {measured} steps measured after the "
          f"warm-up; target 1800 / h / core)",
          ["physics", "grid", "dt [ms]", "updates / step asked", "updates / step done", "steps / h",
           "steps / h / core", "env only, 2 workers", "vs env only"], loop_rows)
    print("RESULT " + " ".join(f"{k}={v}" for k, v in result_fields(rates, results, mvp_ms, asked).items()))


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
    table("MVP update (batch 32, its target over {} of the {} warped copies of each s'), one core".format(
              cfg.mvp.target_transforms, len(cfg.mvp.transforms)),
          ["learner layout", "learner precision", "update b32 [ms]", "vs contiguous fp32"],
          [["channels-last", "fp32", f"{mvp_ms[(True, 'fp32')]:.0f}", f"{base / mvp_ms[(True, 'fp32')]:.2f}x faster"],
           ["channels-last", "bf16", f"{mvp_ms[(True, 'bf16')]:.0f}", f"{base / mvp_ms[(True, 'bf16')]:.2f}x faster"],
           ["contiguous (baseline)", "fp32", f"{base:.0f}", "-"]])
    return results, mvp_ms


def result_fields(rates: dict, results: dict, mvp_ms: dict, asked: float) -> dict[str, str]:
    """The RESULT line's key=value pairs, for what this run measured (`--physics`, `--skip-networks` leave
    some out)."""
    out: dict[str, str] = {}

    def put(key: str, k: tuple, scale: float = 1.0) -> None:
        if k in rates:
            out[key] = f"{rates[k] / scale:.0f}"

    put("env_steps_per_hour_2workers", ("training", 2))
    put("env_steps_per_hour_per_core", ("training", 2), 2)
    put("training_loop_steps_per_hour", ("training", "loop", asked))
    put("training_loop_steps_per_hour_per_core", ("training", "loop", asked), 2)
    put("coarse_loop_steps_per_hour", ("coarse", "loop", asked))
    put("coarsest_env_steps_per_hour_2workers", ("coarsest", 2))
    put("coarsest_loop_steps_per_hour_per_core", ("coarsest", "loop", asked), 2)
    put("coarsest_loop_2updates_steps_per_hour_per_core", ("coarsest", "loop", LEARNER_BOUND_UPDATES), 2)
    put("baseline_default_physics_2workers", ("default", 2))
    if results:
        out["update_ms"] = f"{results['default (CPU)'][0]:.0f}"
        out["update_ms_full_maps"] = f"{results['default (CPU), baseline: full-size maps'][0]:.0f}"
        out["update_ms_contiguous"] = f"{results['default (CPU), baseline: contiguous'][0]:.0f}"
        if BF16 in results:
            out["update_ms_bf16"] = f"{results[BF16][0]:.0f}"
        out["mvp_update_ms"] = f"{mvp_ms[(True, 'fp32')]:.0f}"
        out["mvp_update_ms_bf16"] = f"{mvp_ms[(True, 'bf16')]:.0f}"
        out["mvp_update_ms_contiguous"] = f"{mvp_ms[(False, 'fp32')]:.0f}"
        out["inference13_ms"] = f"{results['default (CPU)'][1]:.0f}"
    return out

if __name__ == "__main__":
    main()
