"""How far is a bfloat16 gradient from the float32 one, at a trained network, module by module?

    .venv/bin/python bench/precision_grad.py --from-run RUN_DIR [--batches N] [--quick]

RUN_DIR is a `qdp_train` run dir (checkpoint.pt, replay.npz) of either method, QDP's SDQN or the MVP baseline. Its
online and target networks are loaded into two learners of its recorded config, one per `sdqn.precision` (fp32,
bf16), and each takes the update training runs on the same N batches of its replay, with the step size set to 0
(the weights stay where the run left them) and gradient clipping lifted (so the two are compared before any
rescaling). For each module of the network the bench prints the cosine between the bf16 and the fp32 gradient and
the bf16 one's relative error (per batch, and of the batches' mean gradient), how coherent the bf16 errors are
over the batches (a bias stays when they are averaged, rounding noise does not), next to the yardstick: the cosine
between the fp32 gradients of two different batches (how much one batch's direction differs from another's, the
noise SGD lives with). Rounding that is small against the yardstick does not change where the updates go on average;
a module whose cosine falls towards the yardstick's is where bfloat16 changes the learning. Also the loss in both,
the update's time on one core, and for QDP how often rounding changes the TD target's greedy sub-actions on s' and
by how much it moves the target.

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


def make_learner(cfg, precision: str):
    """The learner `cfg.method` trains (`qdp_policy.tools.train.make_learner`) in `precision` on the CPU, with QDP's
    gradient clipping lifted (MVP has none)."""
    from qdp_policy.core.learner import make_learner as training_learner

    sdqn = dataclasses.replace(cfg.sdqn, precision=precision, grad_clip_norm=1e4)
    return training_learner(dataclasses.replace(cfg, sdqn=sdqn), torch.device("cpu"))


def gradients(learner, method: str, batches: list) -> tuple[list[dict[str, torch.Tensor]], list[float], float]:
    """Per batch, the gradient of `learner`'s loss by parameter name (its update with a zero step size), the losses,
    and the mean ms per update."""
    for group in learner.optimizer.param_groups:
        group["lr"] = 0.0
    grads, losses, spent = [], [], 0.0
    for b in batches:
        t0 = time.perf_counter()
        if method == "mvp":
            loss = learner.update(b.gray, b.pick_uv, b.reward, b.next_gray, b.next_pick_mask, b.done)
        else:
            loss = learner.update(b)["loss"]
        spent += time.perf_counter() - t0
        losses.append(float(loss))
        grads.append({n: p.grad.detach().clone() for n, p in learner.net.named_parameters() if p.grad is not None})
    return grads, losses, spent / len(batches) * 1000


def target_agreement(learner, batches: list) -> dict[str, float]:
    """QDP's TD target in both precisions at `learner`'s target network: the fraction of next states whose greedy
    (pick, place or theta) bfloat16 rounding changes, and |y_bf16 - y_fp32| mean and max."""
    from qdp_policy.core.sdqn import greedy, learner_autocast

    flips, dy = [], []
    for b in batches:
        args = (torch.as_tensor(b.next_gray)[:, None], torch.as_tensor(b.next_pick_mask),
                torch.as_tensor(b.next_workspace_mask), learner.min_place_distance_px)
        with torch.no_grad():
            g32 = greedy(learner.target, *args)
            with learner_autocast(torch.device("cpu"), "bf16"):
                g16 = greedy(learner.target, *args)
            y32 = learner.td_target(b)
            with learner_autocast(torch.device("cpu"), "bf16"):
                y16 = learner.td_target(b)
        flips.append(((g16.pick_uv != g32.pick_uv).any(1) | (g16.place_uv != g32.place_uv).any(1)
                      | (g16.theta != g32.theta)).numpy())
        dy.append((y16 - y32).abs().numpy())
    flip, d = np.concatenate(flips), np.concatenate(dy)
    return {"greedy_changed": float(flip.mean()), "dy_mean": float(d.mean()), "dy_max": float(d.max())}


def module_of(name: str) -> str:
    """The module a parameter belongs to, for the table: its name's first two parts (pick_encoder.stem, ...)."""
    return ".".join(name.split(".")[:2])


def flat(grad: dict[str, torch.Tensor], names: list[str]) -> torch.Tensor:
    return torch.cat([grad[n].flatten().double() for n in names])


def cosine(a: torch.Tensor, b: torch.Tensor) -> float:
    """cos(a, b); 1.0 where both are zero (nothing to disagree on), 0.0 where only one is."""
    na, nb = float(a.norm()), float(b.norm())
    if na == 0.0 or nb == 0.0:
        return 1.0 if na == nb else 0.0
    return float(a @ b) / (na * nb)


def compare(fp32: list[dict], bf16: list[dict]) -> dict[str, dict[str, float]]:
    """Per module (and "all"): mean and min cosine bf16-fp32 over the batches, the mean relative error
    |g_bf16 - g_fp32| / |g_fp32|, the relative error of the batches' mean gradient (rounding that is random shrinks
    there, a bias does not), the errors' coherence |mean e| / rms |e| (1/sqrt(batches) for independent errors, 1 for
    one error repeated: a bias), and the yardstick: the mean cosine of fp32 gradients of consecutive batches."""
    names = list(fp32[0])
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(module_of(n), []).append(n)
    groups["all"] = names
    out = {}
    for key, members in groups.items():
        f = [flat(g, members) for g in fp32]
        h = [flat(g, members) for g in bf16]
        cos = [cosine(a, b) for a, b in zip(h, f)]
        rel = [float((a - b).norm() / b.norm()) if float(b.norm()) > 0 else 0.0 for a, b in zip(h, f)]
        yard = [cosine(a, b) for a, b in zip(f[:-1], f[1:])]
        mean_f, mean_h = torch.stack(f).mean(0), torch.stack(h).mean(0)
        err = torch.stack(h) - torch.stack(f)
        rms_err = float(err.norm(dim=1).pow(2).mean().sqrt())
        out[key] = {"params": sum(fp32[0][n].numel() for n in members), "cos_mean": float(np.mean(cos)),
                    "cos_min": float(np.min(cos)), "rel_err": float(np.mean(rel)),
                    "mean_rel_err": float((mean_h - mean_f).norm() / mean_f.norm()) if float(mean_f.norm()) else 0.0,
                    "coherence": float(err.mean(0).norm()) / rms_err if rms_err else 0.0,
                    "yardstick": float(np.mean(yard)) if yard else float("nan")}
    return out


def main(argv: list[str] | None = None) -> int:
    from qdp_policy.core.checkpoint import load_checkpoint, load_net_state
    from qdp_policy.core.learner import replay_side_px
    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.core.train_config import recorded_train_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--from-run", type=Path, required=True, help="a qdp_train run dir (checkpoint.pt, replay.npz)")
    parser.add_argument("--batches", type=int, default=None, help="batches compared (default 24, --quick 6)")
    parser.add_argument("--quick", action="store_true", help="6 batches (a minute for MVP)")
    args = parser.parse_args(argv)
    n_batches = args.batches if args.batches is not None else (6 if args.quick else 24)
    if not 2 <= n_batches <= 99:
        parser.error(f"--batches must be 2 to 99 (the target network must not be synced meanwhile), got {n_batches}")
    ckpt, replay = args.from_run / "checkpoint.pt", args.from_run / "replay.npz"
    if not replay.is_file():
        parser.error(f"{replay} is missing: --from-run needs a qdp_train run dir with checkpoint.pt and replay.npz")
    cfg = recorded_train_config(ckpt)
    payload = load_checkpoint(ckpt, map_location="cpu")
    torch.set_num_threads(1)
    buffer = ReplayBuffer(max(cfg.replay_capacity, 1), replay_side_px(cfg))
    buffer.load(replay)
    if len(buffer) < cfg.sdqn.batch_size:
        parser.error(f"{replay} holds {len(buffer)} transitions, fewer than a batch ({cfg.sdqn.batch_size})")
    rng = np.random.default_rng(cfg.seed)
    batches = [buffer.gather(rng.integers(0, len(buffer), cfg.sdqn.batch_size)) for _ in range(n_batches)]
    print(f"[precision_grad] {cfg.method} run {args.from_run} at {payload['counters'].get('env_steps', 0)} env steps: "
          f"{n_batches} batches of {cfg.sdqn.batch_size} from its {len(buffer)} transitions", flush=True)
    runs, targets = {}, None
    for precision in ("fp32", "bf16"):
        learner = make_learner(cfg, precision)
        load_net_state(learner.net, payload["net"], ckpt)
        load_net_state(learner.target, payload.get("target", payload["net"]), ckpt)
        if cfg.method == "qdp" and precision == "fp32":
            targets = target_agreement(learner, batches)
        runs[precision] = gradients(learner, cfg.method, batches)
        print(f"[precision_grad] {precision}: {runs[precision][2]:.0f} ms per update, "
              f"loss {np.mean(runs[precision][1]):.4f}", flush=True)
    stats = compare(runs["fp32"][0], runs["bf16"][0])
    rows = [[key, f"{s['params']}", f"{s['cos_mean']:.5f}", f"{s['cos_min']:.5f}", f"{s['rel_err']:.4f}",
             f"{s['mean_rel_err']:.4f}", f"{s['coherence']:.2f}", f"{s['yardstick']:.3f}"] for key, s in stats.items()]
    table(f"bfloat16 against float32 gradients: {cfg.method} network of {args.from_run.name}, {n_batches} batches, "
          f"the same weights and targets", ["module", "params", "cos(bf16, fp32) mean", "min",
                                            "|bf16 - fp32| / |fp32|", "same, of the batches' mean",
                                            f"error coherence (random {1 / np.sqrt(n_batches):.2f}, bias 1)",
                                            "yardstick: cos(fp32, next batch's)"], rows)
    loss32, loss16 = np.array(runs["fp32"][1]), np.array(runs["bf16"][1])
    table("loss and time per update, one core", ["precision", "mean loss", "max |loss - fp32's|", "ms / update"],
          [["fp32", f"{loss32.mean():.4f}", "0", f"{runs['fp32'][2]:.0f}"],
           ["bf16", f"{loss16.mean():.4f}", f"{np.abs(loss16 - loss32).max():.2e}", f"{runs['bf16'][2]:.0f}"]])
    if targets is not None:
        print(f"\nTD targets (the target network's greedy on s'): bfloat16 changes the greedy pick, place or theta on "
              f"{targets['greedy_changed']:.2f} of the {n_batches * cfg.sdqn.batch_size} states, and moves y by "
              f"{targets['dy_mean']:.4f} on average, {targets['dy_max']:.4f} at most")
    worst = min((k for k in stats if k != "all"), key=lambda k: stats[k]["cos_mean"])
    print("RESULT " + " ".join(f"{k}={v}" for k, v in {
        "method": cfg.method, "batches": n_batches, "cos_all": f"{stats['all']['cos_mean']:.5f}",
        "rel_err_all": f"{stats['all']['rel_err']:.4f}", "mean_rel_err_all": f"{stats['all']['mean_rel_err']:.4f}",
        "coherence_all": f"{stats['all']['coherence']:.2f}",
        "yardstick_all": f"{stats['all']['yardstick']:.3f}",
        "worst_module": worst, "worst_cos": f"{stats[worst]['cos_mean']:.5f}",
        "fp32_ms": f"{runs['fp32'][2]:.0f}", "bf16_ms": f"{runs['bf16'][2]:.0f}",
        **({"greedy_changed": f"{targets['greedy_changed']:.2f}", "target_dy_mean": f"{targets['dy_mean']:.4f}"}
           if targets is not None else {})}.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
