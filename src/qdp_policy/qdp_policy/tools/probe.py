"""Does a policy's place-net depend on the pick? (`qdp_probe_place`)

    qdp_probe_place models/qdp_policy.pt runs/other.pt --cloths 3 --picks 24

For each checkpoint and each of a few held-out crumpled cloths (the normal evaluation set's first seeds, image
unrotated), the place Q-map Q2 is computed for many picks on the cloth of the same image. A place-net that uses
the pick gives different maps, and different best places, for different picks; one that ignores it gives the
same map whatever was picked: a location prior. Printed per checkpoint: the distinct greedy places over the
picks, the spread of Q2 across picks against its spread across pixels, and the median pick-to-greedy-place
distance. It is the check for `net.place_pick_offset` (config/train.yaml: the place decoder also sees each pixel's
offset from the pick). The checkpoints and counts are checked before a cloth is made (qdp_common.cli).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qdp_common import cli


@dataclass(frozen=True)
class ProbeResult:
    picks: int
    distinct_places: int
    """Distinct greedy (workspace-masked argmax) places over the picks."""
    std_over_picks: float
    """Per workspace pixel, the std of Q2 across the picks, averaged over the pixels."""
    std_over_pixels: float
    """Per pick, the std of Q2 across the workspace pixels, averaged over the picks."""
    median_distance_px: float


def probe_place(net, gray: np.ndarray, cloth_mask: np.ndarray, workspace_mask: np.ndarray, picks: int,
                rng: np.random.Generator) -> ProbeResult:
    """Q2 of `net` (a QdpNet) on one (D, D) image for `picks` random pixels of `cloth_mask`."""
    import torch

    from qdp_policy.core.nets import crop_at
    from qdp_policy.core.sdqn import to_tensor_image

    cloth = np.argwhere(cloth_mask)  # (v, u)
    if len(cloth) == 0:
        raise ValueError("the cloth mask is empty: nothing to pick")
    if not workspace_mask.any():
        raise ValueError("the workspace mask is empty: nowhere to place")
    chosen = cloth[rng.choice(len(cloth), size=min(picks, len(cloth)), replace=False)]
    dev = next(net.parameters()).device
    s = to_tensor_image(gray[None], dev)
    ws = torch.as_tensor(workspace_mask, device=dev)
    maps, places = [], []
    net.eval()
    with torch.no_grad():
        picked = net.pick(s)
        for v, u in chosen:
            uv = torch.tensor([[int(u), int(v)]], device=dev)
            _, q2 = net.place(s, picked, crop_at(s, uv, net.cfg.crop_px), uv)
            q2 = q2[0]
            maps.append(q2[ws].cpu().numpy())
            flat = int(q2.masked_fill(~ws, float("-inf")).flatten().argmax())
            places.append((flat % q2.shape[1], flat // q2.shape[1]))
    maps_arr = np.array(maps)
    dist = [np.hypot(p[0] - c[1], p[1] - c[0]) for p, c in zip(places, chosen)]
    return ProbeResult(len(chosen), len(set(places)), float(maps_arr.std(axis=0).mean()),
                       float(maps_arr.std(axis=1).mean()), float(np.median(dist)))


PROG = "qdp_probe_place"


def _load_net(path: Path):
    """The QdpNet of a QDP checkpoint (CheckpointError: missing, corrupt, or MVP's, which has no place-net)."""
    from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state
    from qdp_policy.core.nets import QdpNet

    payload = load_checkpoint(path)
    if payload["train_config"].get("method", "qdp") != "qdp":
        raise CheckpointError(f"{path} is not a QDP checkpoint: MVP has no place-net")
    net = QdpNet(payload["net_config"])
    load_net_state(net, payload["net"], path)
    return net


@cli.entry_point(PROG)
def main(argv: list[str] | None = None) -> int:
    parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", metavar="CHECKPOINT",
                        type=cli.loadable_file(_load_net, "a QDP checkpoint (qdp_train, method qdp)"))
    parser.add_argument("--cloths", type=cli.integer(1, 50), default=3,
                        help="held-out cloths (normal set, first seeds)")
    parser.add_argument("--picks", type=cli.integer(2, 500), default=24, help="picks per cloth")
    args = parser.parse_args(argv)
    nets = [_load_net(path) for path in args.checkpoints]
    sides = {n.cfg.image_side_px for n in nets}
    if len(sides) > 1:
        raise cli.UsageError("CHECKPOINT", " ".join(map(str, args.checkpoints)), "checkpoints whose nets see images "
                             "of one size (probe the others separately)", f"they see {sorted(sides)} px")
    if cli.check_only():
        return cli.checked(PROG)
    import torch

    from qdp_policy.core.env import ClothEnv
    from qdp_policy.core.evaluation import EVAL_SETS
    from qdp_policy.core.train_config import load_train_config

    torch.set_num_threads(1)
    cfg = load_train_config()
    seed = EVAL_SETS["normal"][1]
    results: list[list[ProbeResult]] = [[] for _ in nets]
    with ClothEnv(cfg.sim_config(), cfg.primitives(), sides.pop(), 1) as env:
        for i in range(args.cloths):
            obs = env.reset(np.random.default_rng(seed * 1000 + i))
            for k, net in enumerate(nets):
                results[k].append(probe_place(net, obs.gray, obs.pick_mask(), obs.workspace_mask, args.picks,
                                              np.random.default_rng(i)))
    print(f"{args.cloths} held-out cloths x {args.picks} picks each, image unrotated\n")
    print("| checkpoint | place_pick_offset | distinct greedy places per cloth | Q2 std over picks | "
          "Q2 std over pixels | median pick-to-place |")
    print("|---|---|---|---|---|---|")
    for path, net, res in zip(args.checkpoints, nets, results):
        print(f"| {path} | {net.cfg.place_pick_offset} | "
              f"{np.mean([r.distinct_places for r in res]):.1f} of {res[0].picks} | "
              f"{np.mean([r.std_over_picks for r in res]):.3f} | {np.mean([r.std_over_pixels for r in res]):.3f} | "
              f"{np.median([r.median_distance_px for r in res]):.1f} px |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
