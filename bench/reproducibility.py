"""Does this machine reproduce the stored evaluation bit for bit? And if not, which layer diverges first?

Two evaluations with the same code, checkpoints and starts on two machines can give figures a few pp apart.
Whether that is the machine or how the evaluations were run cannot be told afterwards. This bench answers it on
the spot: it recomputes, layer by
layer from the bottom up, what an evaluation episode is made of and compares each layer with a reference that a
run on one machine stored (`bench/reference/reproducibility.json`, with that machine's CPU and library versions):

- `libm`, `numpy f64`, `numpy f32`: transcendental functions on fixed inputs (glibc's and NumPy's own kernels,
  both picked at run time for the CPU);
- `crumple`: evaluation cloth 0 of the normal set crumpled in place (PyBullet's deformable solver), its vertices;
  and the same crumple again in the same process (the in-run baseline: a layer that differs from itself here is
  not deterministic, whatever the reference says);
- `render`: the policy's 128 x 128 view of that start (PyBullet's CPU renderer, OpenCV's resize);
- `rotate`: the 13 rotated views the greedy policy searches (OpenCV's warpAffine);
- `q-maps`: the shipped QDP drag network's Q-maps over those views (PyTorch's CPU kernels, one thread);
- `episode random`, `episode qdp`: the first interactions of evaluation cloth 0 exactly as `qdp_evaluate` runs
  them (drag, duration learnt), their coverages.

Each row says whether the layer is bit-identical to the reference and, where it is not, by how much it differs.
The first layer that differs is where to look; the layers after it may differ because of it. The cloth is
chaotic (a last-bit difference in one vertex becomes a different episode within a few moves), while a Q-map may
differ in its last bits without changing an argmax (PyTorch forced to its SSE kernels on one machine:
Q-maps 4.5e-7 apart, the episodes bit-identical). `--record` stores
this machine's values as the reference (do it only on purpose, and say so in the commit). Runs on the CPU even
where CUDA is present.

    .venv/bin/python bench/reproducibility.py [--quick] [--record] [--reference PATH]

`--quick`: one interaction per episode instead of three (about half the time). Last line `RESULT key=value ...`.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
REFERENCE = REPO / "bench" / "reference" / "reproducibility.json"
CHECKPOINT = REPO / "models" / "qdp_drag_delta_s2.pt"
OVERRIDES = ("action.primitive=drag", "action.parameter=duration_s")
"""As the drag evaluations: `qdp_evaluate --set action.primitive=drag --set action.parameter=duration_s`."""
INTERACTIONS = 3
FORMAT_VERSION = 1
LAYERS = ("libm", "numpy f64", "numpy f32", "crumple", "crumple, again in this process", "render", "rotate", "q-maps",
          "episode random", "episode qdp")
"""The layers in the order they are computed, bottom up."""


def digest(*arrays: np.ndarray) -> str:
    """A short hash of the arrays' exact bytes (and shapes and dtypes)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def layer(hash_of: str, values: np.ndarray | list[float], unit: str) -> dict:
    """A layer's record: the hash of its full output and a few of its values, to say how far apart two runs are."""
    return {"hash": hash_of, "values": [float(v) for v in np.asarray(values, dtype=np.float64).ravel()], "unit": unit}


def math_layers() -> dict[str, dict]:
    rng = np.random.default_rng(12345)
    x = rng.uniform(-10.0, 10.0, 4096)
    pos = np.abs(x) + 1e-3
    libm = np.array([f(v) for v in x[:1024] for f in (math.sin, math.cos, math.exp, math.tanh)]
                    + [math.log(v) for v in pos[:1024]] + [math.atan2(a, b) for a, b in zip(x[:512], x[512:1024])]
                    + [math.pow(v, 1.7) for v in pos[:1024]])
    f64 = np.concatenate([np.sin(x), np.cos(x), np.exp(x), np.log(pos), np.arctan2(x[:2048], x[2048:]),
                          np.power(pos, 1.7), np.tanh(x)])
    x32, pos32 = x.astype(np.float32), pos.astype(np.float32)
    f32 = np.concatenate([np.sin(x32), np.cos(x32), np.exp(x32), np.log(pos32), np.tanh(x32)])
    return {"libm": layer(digest(libm), libm[::256], "1"),
            "numpy f64": layer(digest(f64), f64[::512], "1"),
            "numpy f32": layer(digest(f32), f32[::512], "1")}


def physics_layers(interactions: int) -> dict[str, dict]:
    import torch

    from qdp_policy.core.env import ClothEnv
    from qdp_policy.core.eval_methods import make_actor
    from qdp_policy.core.evaluation import EVAL_SETS, run_episode
    from qdp_policy.core.inference import PolicyRunner
    from qdp_policy.core.observation import angles_deg, rotate
    from qdp_policy.core.train_config import load_train_config

    torch.set_num_threads(1)
    cfg = load_train_config(None, OVERRIDES)
    sim, prims = cfg.sim_config(), cfg.primitives()
    _preset, set_seed = EVAL_SETS["normal"]
    seed = set_seed * 1000  # cloth 0, as qdp_evaluate seeds it
    out: dict[str, dict] = {}
    with ClothEnv(sim, prims, cfg.net.image_side_px, interactions) as env:
        for name in ("crumple", "crumple, again in this process"):
            obs = env.reset(np.random.default_rng(seed))
            v = env.world.vertices()
            out[name] = layer(digest(v), v, "m")
        out["render"] = layer(digest(obs.gray, obs.depth_m, obs.cloth_mask), [obs.gray.sum(), obs.depth_m.sum(),
                                                                             obs.cloth_mask.sum()], "sum")
        views = [rotate(obs, a) for a in angles_deg(13)]
        grays = np.stack([v.gray for v in views])
        out["rotate"] = layer(digest(grays, np.stack([v.pick_mask for v in views])), grays.sum(axis=(1, 2)), "sum")
        runner = PolicyRunner.from_checkpoint(CHECKPOINT, device="cpu", workspace=sim.workspace)
        best = runner.policy._greedy_views(views, 0, obs.camera)  # the policy's own batched greedy pass
        q_pick = best.q_pick.numpy()
        out["q-maps"] = layer(digest(q_pick, best.q_place.numpy(), best.q_theta.numpy()),
                              np.concatenate([q_pick.reshape(13, -1).max(axis=1), best.q_theta.numpy().ravel()]),
                              "Q")
        spec = cfg.action.spec(prims)
        for name, kind, path in (("episode random", "random", None), ("episode qdp", "qdp", str(CHECKPOINT))):
            act, _ = make_actor(kind, path, None, spec, sim.workspace)
            covs, _thetas, _grasps, actions, _qs, _moves, _stop = run_episode(env, act, seed, interactions)
            out[name] = layer(digest(np.array(covs), np.array(actions)), covs, "coverage")
    return out


def machine() -> dict[str, str]:
    cpu, flags = platform.processor() or "?", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
            elif line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    versions = {}
    for dist in ("numpy", "torch", "pybullet", "opencv-python-headless"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "-"
    return {"cpu": cpu, "isa": " ".join(f for f in ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512_vnni")
                                         if f in flags),
            "libc": " ".join(platform.libc_ver()), "python": platform.python_version(), **versions}


def compare(current: dict[str, dict], reference: dict[str, dict]) -> list[dict]:
    """Per layer: identical to the reference, or the largest difference over the values both have (a shorter run,
    `--quick`, compares the values it has: an episode's first coverages); 'no reference' where none is stored."""
    rows = []
    for name, cur in current.items():
        ref = reference.get(name)
        if ref is None:
            rows.append({"layer": name, "status": "no reference", "max_diff": math.nan, "unit": cur["unit"]})
            continue
        n = min(len(cur["values"]), len(ref["values"]))
        a, b = np.array(cur["values"][:n]), np.array(ref["values"][:n])
        diff = float(np.max(np.abs(a - b))) if n else math.nan
        same_length = len(cur["values"]) == len(ref["values"])
        if same_length and cur["hash"] == ref["hash"]:
            status = "identical"
        elif not same_length:  # a shorter (quick) episode: the prefix decides
            status = "identical (prefix)" if diff == 0.0 else "differs"
        else:
            status = "differs"
        rows.append({"layer": name, "status": status, "max_diff": diff, "unit": cur["unit"]})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="one interaction per episode instead of three")
    parser.add_argument("--record", action="store_true", help="store this machine's values as the reference")
    parser.add_argument("--reference", type=Path, default=REFERENCE)
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported: one thread, as the evaluations ran
    os.environ["CUDA_VISIBLE_DEVICES"] = ""  # the CPU path, on any machine
    if args.record and args.quick:
        parser.error("--record needs the full run (drop --quick)")
    interactions = 1 if args.quick else INTERACTIONS
    t0 = time.perf_counter()
    here = machine()
    print("this machine: " + ", ".join(f"{k} {v}" for k, v in here.items()), flush=True)
    current = math_layers()
    print(f"[repro] math layers in {time.perf_counter() - t0:.1f} s; physics and networks "
          f"({interactions} interaction(s) per episode) ...", flush=True)
    current.update(physics_layers(interactions))
    assert tuple(current) == LAYERS, f"layers {tuple(current)} are not LAYERS"
    wall = time.perf_counter() - t0
    if args.record:
        args.reference.parent.mkdir(parents=True, exist_ok=True)
        args.reference.write_text(json.dumps({"format_version": FORMAT_VERSION, "machine": here,
                                              "recorded": time.strftime("%Y-%m-%d"), "layers": current},
                                             indent=1) + "\n")
        print(f"recorded {len(current)} layers as the reference in {args.reference} ({wall:.0f} s)")
        print(f"RESULT recorded=1 layers={len(current)} wall_s={wall:.0f}")
        return 0
    try:
        stored = json.loads(args.reference.read_text())
        reference, ref_machine = stored["layers"], stored["machine"]
        if stored.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"format_version {stored.get('format_version')!r}, this bench reads {FORMAT_VERSION}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"reproducibility: cannot read the reference {args.reference}: {exc}; run with --record to store one",
              file=sys.stderr)
        return 2
    print("reference:    " + ", ".join(f"{k} {v}" for k, v in ref_machine.items())
          + f" (recorded {stored.get('recorded', '?')})")
    rows = compare(current, reference)
    base = current["crumple"]["hash"] == current["crumple, again in this process"]["hash"]
    print(f"\nin-process baseline: the same crumple twice in one process is "
          f"{'bit-identical' if base else 'DIFFERENT (this build is not deterministic)'}\n")
    print("| layer | against the reference | largest difference |")
    print("|---|---|---|")
    for r in rows:
        d = "-" if r["max_diff"] == 0.0 or math.isnan(r["max_diff"]) else f"{r['max_diff']:.3g} {r['unit']}"
        print(f"| {r['layer']} | {r['status']} | {d} |")
    differing = [r["layer"] for r in rows if r["status"] == "differs"]
    first = differing[0] if differing else "none"
    print(f"\nfirst layer that differs: {first}" + ("" if not differing else
          " (the layers after it may differ because of it)") + f"; {wall:.0f} s")
    print(f"RESULT layers={len(rows)} identical={sum(r['status'].startswith('identical') for r in rows)} "
          f"first_differing={first.replace(' ', '_').replace(',', '')} in_process_deterministic={int(base)} "
          f"wall_s={wall:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
