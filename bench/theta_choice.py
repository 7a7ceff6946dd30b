"""Q3's choice of the lift height against the measured headroom: does the theta-net rank the heights as the
physics does?

On the headroom bench's states (results/headroom/headroom.csv, bench/adaptation_headroom.py: every height run
twice from each state, the second time perturbed), each policy's theta-net values every height at the state's
own pick and place (the scripted corner rule's or the shipped policy's, as the bench ran them; the image
unrotated). Per policy and state distribution:
- `captured`: the replicate's mean gain at the height the policy's Q3 chooses, minus the best fixed height's
  (chosen on the first runs), with a 95 % bootstrap over cloths; the oracle's is the headroom H. A policy that
  always chooses one height captures at most zero.
- `rank`: the mean over states of the Spearman correlation of Q3 with the measured gain (both runs' mean).
- the heights it chose.
The baseline in the same run is the shipped policy (models/qdp_policy.pt). Each state is rebuilt in the world
from its seed, checked to be the state the headroom bench ran (`same_start` on the bench's own rebuild).

    .venv/bin/python bench/theta_choice.py --policies shipped=models/qdp_policy.pt new=models/qdp_theta.pt
        [--headroom results/headroom/headroom.csv] [--distributions crumpled policy folded sizes] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from adaptation_headroom import DISTRIBUTIONS, FOLD_KINDS, SEED_BASE, Bench, State

from qdp_policy.core.headroom import choice
from qdp_policy.core.inference import PolicyRunner
from qdp_policy.core.sdqn import q3_at, to_tensor_image
from qdp_policy.tools.headroom_report import groups, matrices, read_runs

ROOT = Path(__file__).resolve().parent.parent
BOOTSTRAP_SEED = 0
PARAMETER = "lift_height_m"


def state_of(row: dict) -> State:
    """The bench's State of one headroom.csv row."""
    distribution, seed = row["distribution"], int(row["seed"])
    fold = FOLD_KINDS[(seed - SEED_BASE["folded"]) % len(FOLD_KINDS)] if distribution == "folded" else ""
    return State(distribution, seed, preset=row["preset"], step=int(row["step"]), fold=fold)


def pixel(obs, point_m: np.ndarray) -> tuple[int, int]:
    uv, _depth = obs.camera.world_to_pixel(np.asarray(point_m, float))
    u, v = obs.camera.pixel_index(uv)
    return int(u), int(v)


def policy_scores(bench: Bench, runners: dict[str, PolicyRunner], states: list[State], values: list[float]
                  ) -> dict[str, np.ndarray]:
    """(S, V) Q3 of each policy at each state's pick and place; a policy's values must be the headroom's."""
    out = {name: np.zeros((len(states), len(values))) for name in runners}
    for name, runner in runners.items():
        have = [round(float(v), 6) for v in runner.spec.values]
        if have != [round(v, 6) for v in values]:
            raise SystemExit(f"{name}: its theta values {have} are not the headroom's {values}")
    for i, state in enumerate(states):
        _executor, pick, place = bench.build(state)
        obs = bench.env.observe()
        pick_uv = torch.tensor([pixel(obs, pick)])
        place_uv = torch.tensor([pixel(obs, place)])
        for name, runner in runners.items():
            net, dev = runner.policy.net, runner.policy.device
            gray = to_tensor_image(obs.gray, dev)
            out[name][i] = q3_at(net, gray, pick_uv.to(dev), place_uv.to(dev))[0].cpu().numpy()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policies", nargs="+", default=[f"shipped={ROOT / 'models' / 'qdp_policy.pt'}"],
                        help="NAME=CHECKPOINT ...; the first is the baseline")
    parser.add_argument("--headroom", type=Path, default=ROOT / "results" / "headroom" / "headroom.csv")
    parser.add_argument("--distributions", nargs="+", choices=DISTRIBUTIONS, default=list(DISTRIBUTIONS))
    parser.add_argument("--quick", action="store_true", help="3 states per distribution")
    args = parser.parse_args()
    runners = {}
    for text in args.policies:
        name, sep, path = text.partition("=")
        if not sep or not name or not Path(path).is_file():
            parser.error(f"--policies: {text!r} is not allowed; expected NAME=CHECKPOINT with an existing file")
        runners[name] = PolicyRunner.from_checkpoint(path, device="cpu")
    if not args.headroom.is_file():
        parser.error(f"--headroom: {args.headroom} does not exist; run bench/adaptation_headroom.py first")
    torch.set_num_threads(1)
    rows = [r for r in read_runs(args.headroom) if r["physics"] == "train" and r["parameter"] == PARAMETER]
    bench = Bench("train", 3.0)
    results = []
    t0 = time.perf_counter()
    try:
        for (_physics, _parameter, distribution, _actor), sel in groups(rows).items():
            if distribution not in args.distributions:
                continue
            values, keys, cloths, first, replicate, _dropped = matrices(sel)
            if args.quick:
                keys, cloths, first, replicate = keys[:3], cloths[:3], first[:3], replicate[:3]
            by_key = {r["state"]: r for r in sel}
            states = [state_of(by_key[k]) for k in keys]
            scores = policy_scores(bench, runners, states, values)
            for name in runners:
                res = choice(first, replicate, cloths, scores[name], np.random.default_rng(BOOTSTRAP_SEED))
                results.append((distribution, name, len(keys), res, values))
            print(f"  {distribution}: {len(keys)} states ({time.perf_counter() - t0:.0f} s)", flush=True)
    finally:
        bench.close()
    print("\n| distribution | policy | states | H (oracle) [pp] | captured [pp] (95 % interval) | Q3 rank corr. "
          "| heights chosen |")
    print("|---|---|---:|---:|---|---:|---|")
    for distribution, name, n, res, values in results:
        chosen = ", ".join(f"{v:g}: {c}" for v, c in zip(values, res.chosen_counts) if c)
        print(f"| {distribution} | {name} | {n} | {res.headroom:+.1f} | {res.captured:+.1f} ({res.low:+.1f} .. "
              f"{res.high:+.1f}) | {res.rank_correlation:+.2f} | {chosen} |")
    summary = []
    for name in runners:
        mine = [r for _d, nm, _n, r, _v in results if nm == name]
        summary.append(f"{name}_captured_pp={np.mean([r.captured for r in mine]):.2f} "
                       f"{name}_rank={np.nanmean([r.rank_correlation for r in mine]):.2f}")
    heads = np.mean([r.headroom for _d, nm, _n, r, _v in results if nm == next(iter(runners))])
    print(f"RESULT headroom_pp={heads:.2f} " + " ".join(summary))


if __name__ == "__main__":
    main()
