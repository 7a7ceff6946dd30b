"""Does a bfloat16 learner learn what the float32 one does? `sdqn.precision` bf16 against fp32 on the same data.

    .venv/bin/python bench/precision_ab.py --from-run RUN_DIR [--updates N] [--states N] [--quick]

Three fresh QDP networks of the source run's recorded config are trained offline on its replay (RUN_DIR holds a
`qdp_train` run's checkpoint.pt and replay.npz), each batch drawn uniformly from the whole buffer with the same
sampling seed: float32 with the config's seed (the reference), bfloat16 with the same seed, and float32 with the
next seed (the yardstick: how far two float32 runs differ by their initialisation alone). Each is then asked for
its greedy decision on replay states (their s'), and compared with the reference: the same pick and place within
`--near-px`, the same theta, and its max Q3 against the reference's. bfloat16 learns the same thing if it is no
further from the reference than the other seed is. Timings are per update on one core (torch threads = 1);
the update is `SdqnLearner.update` as training runs it.

The last line is `RESULT key=value ...`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch

from report import table


def train(cfg, buffer, updates: int, precision: str, seed: int, sample_seed: int) -> tuple[object, list[float], float]:
    """(learner, losses, ms per update) after `updates` updates on batches drawn uniformly from `buffer`."""
    from qdp_policy.core.learner import make_learner

    learner = make_learner(dataclasses.replace(cfg, seed=seed, sdqn=dataclasses.replace(cfg.sdqn, precision=precision)),
                           torch.device("cpu"))
    rng = np.random.default_rng(sample_seed)
    losses, spent = [], 0.0
    for _ in range(updates):
        batch = buffer.gather(rng.integers(0, len(buffer), cfg.sdqn.batch_size))
        t0 = time.perf_counter()
        losses.append(learner.update(batch)["loss"])
        spent += time.perf_counter() - t0
    return learner, losses, spent / updates * 1000


def decisions(learner, buffer, idx: np.ndarray, chunk: int = 32) -> dict[str, np.ndarray]:
    """The float32 greedy decision (as the policy acts) of `learner`'s online network on the s' of `idx`."""
    from qdp_policy.core.nets import QdpNet
    from qdp_policy.core.sdqn import greedy

    net = QdpNet(learner.net_config).eval()
    net.load_state_dict(learner.net.state_dict())
    out: dict[str, list] = {"pick": [], "place": [], "theta": [], "q3": []}
    with torch.no_grad():
        for start in range(0, len(idx), chunk):
            b = buffer.gather(idx[start:start + chunk])
            g = greedy(net, torch.as_tensor(b.next_gray)[:, None], torch.as_tensor(b.next_pick_mask),
                       torch.as_tensor(b.next_workspace_mask), learner.min_place_distance_px)
            out["pick"].append(g.pick_uv.numpy())
            out["place"].append(g.place_uv.numpy())
            out["theta"].append(g.theta.numpy())
            out["q3"].append(g.value.numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


def agreement(a: dict, ref: dict, near_px: float) -> dict[str, float]:
    """Fractions of states where `a` picks / places within `near_px` of `ref` and chooses its theta; the mean
    absolute difference of their max Q3."""
    near = lambda k: float(np.mean(np.linalg.norm(a[k] - ref[k], axis=1) <= near_px))  # noqa: E731
    return {"pick": near("pick"), "place": near("place"), "theta": float(np.mean(a["theta"] == ref["theta"])),
            "q3_abs": float(np.mean(np.abs(a["q3"] - ref["q3"])))}


def main(argv: list[str] | None = None) -> int:
    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.core.train_config import recorded_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--from-run", type=Path, required=True, help="a qdp_train run dir (checkpoint.pt, replay.npz)")
    parser.add_argument("--updates", type=int, default=None, help="updates per network (default 800, --quick 100)")
    parser.add_argument("--states", type=int, default=256, help="replay states the decisions are compared on")
    parser.add_argument("--near-px", type=float, default=4.0, help="a pick or place this close counts as the same")
    parser.add_argument("--quick", action="store_true", help="100 updates per network (a few minutes)")
    args = parser.parse_args(argv)
    updates = args.updates if args.updates is not None else (100 if args.quick else 800)
    if updates < 10 or args.states < 1:
        parser.error(f"--updates must be >= 10 and --states >= 1, got {updates} and {args.states}")
    ckpt, replay = args.from_run / "checkpoint.pt", args.from_run / "replay.npz"
    if not replay.is_file():
        parser.error(f"{replay} is missing: --from-run needs a qdp_train run dir with checkpoint.pt and replay.npz")
    cfg = recorded_train_config(ckpt)
    if cfg.method != "qdp":
        parser.error(f"{ckpt} is a {cfg.method!r} run; this compares QDP learners (method qdp)")
    torch.set_num_threads(1)
    buffer = ReplayBuffer(max(cfg.replay_capacity, 1), cfg.net.image_side_px)
    buffer.load(replay)
    if len(buffer) < cfg.sdqn.batch_size:
        parser.error(f"{replay} holds {len(buffer)} transitions, fewer than a batch ({cfg.sdqn.batch_size})")
    idx = np.random.default_rng(12345).choice(len(buffer), size=min(args.states, len(buffer)), replace=False)
    print(f"[precision_ab] {len(buffer)} transitions from {args.from_run}; {updates} updates per network; "
          f"{len(idx)} states compared", flush=True)

    runs = {}
    for label, precision, seed in (("fp32, seed s (reference)", "fp32", cfg.seed), ("bf16, seed s", "bf16", cfg.seed),
                                   ("fp32, seed s + 1 (yardstick)", "fp32", cfg.seed + 1)):
        learner, losses, ms = train(cfg, buffer, updates, precision, seed, sample_seed=cfg.seed)
        runs[label] = (losses, ms, decisions(learner, buffer, idx))
        print(f"[precision_ab] {label}: {ms:.0f} ms per update, loss {np.mean(losses[:10]):.3f} -> "
              f"{np.mean(losses[-max(10, updates // 5):]):.3f}", flush=True)
    ref = runs["fp32, seed s (reference)"][2]
    rows, result = [], {}
    for label, (losses, ms, dec) in runs.items():
        agree = agreement(dec, ref, args.near_px)
        tail = float(np.mean(losses[-max(10, updates // 5):]))
        rows.append([label, f"{ms:.0f}", f"{np.mean(losses[:10]):.3f}", f"{tail:.3f}", f"{agree['pick']:.2f}",
                     f"{agree['place']:.2f}", f"{agree['theta']:.2f}", f"{agree['q3_abs']:.3f}",
                     f"{float(np.mean(dec['q3'])):.3f}"])
        key = label.split(",")[0] + ("_s1" if "+ 1" in label else "")
        result.update({f"{key}_ms": f"{ms:.0f}", f"{key}_loss": f"{tail:.4f}",
                       f"{key}_pick_agree": f"{agree['pick']:.2f}", f"{key}_place_agree": f"{agree['place']:.2f}",
                       f"{key}_theta_agree": f"{agree['theta']:.2f}", f"{key}_q3_abs": f"{agree['q3_abs']:.4f}"})
    table(f"bfloat16 against float32 learners: {updates} updates each on {len(buffer)} transitions of "
          f"{args.from_run.name}; decisions on {len(idx)} of its states against the reference's (within "
          f"{args.near_px:g} px), one core",
          ["learner", "ms / update", "loss, first 10", f"loss, last {max(10, updates // 5)}", "same pick",
           "same place", "same theta", "|max Q3 - ref|", "mean max Q3"], rows)
    print("RESULT " + " ".join(f"{k}={v}" for k, v in result.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
