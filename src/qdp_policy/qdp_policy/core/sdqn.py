"""The augmented-state Sequential DQN: greedy sub-actions one after another, one shared TD target.

Sub-actions a_pick, a_place, a_theta are chosen argmax after argmax on the same image; the place is chosen
without stepping the environment. The intermediate transitions carry zero reward and gamma = 0 between
them, so every head regresses the same target: the target network's Q3 at the next state,

    y = reward_scale * r + gamma * (1 - done) * max_theta Q3'(s', pick'*, place'*, theta)

with pick'* and place'* the target network's own greedy choices on s' (Huber loss, Adam).
"""

from __future__ import annotations

import contextlib
import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from qdp_policy.core.nets import NetConfig, QdpNet, crop_at, in_float32, training_layout, value_at_upsampled
from qdp_policy.core.replay import Batch

NEG_INF = -1e9


REWARDS = ("coverage", "coverage_change")


def step_reward(kind: str, coverage_before: float, coverage_after: float) -> float:
    """The reward of one environment step from the normalised coverage before and after it (`SdqnConfig.reward`)."""
    if kind == "coverage":
        return float(coverage_after)
    if kind == "coverage_change":
        return float(coverage_after - coverage_before)
    raise ValueError(f"reward {kind!r} is not one of {sorted(REWARDS)}")


def recorded_reward(train_config: dict | None) -> str:
    """The reward a checkpoint's recorded train config used; "coverage" (the default) where it records none."""
    return str(((train_config or {}).get("sdqn") or {}).get("reward", "coverage"))


PRECISIONS = ("fp32", "bf16")


def learner_autocast(device: torch.device, precision: str) -> contextlib.AbstractContextManager:
    """The context a learner's forward passes run in: bfloat16 autocast on `device` for "bf16", nothing for
    "fp32" (see `SdqnConfig.precision`)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not one of {list(PRECISIONS)}")
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16)


BF16_CPU_FLAGS = ("avx512_bf16", "amx_bf16")
"""/proc/cpuinfo flags of the x86 CPUs whose bfloat16 convolutions oneDNN runs natively."""


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> set[str] | None:
    """The first CPU's flags in `cpuinfo`, None where it cannot be read (not Linux)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return set(value.split())
    return None


def precision_warnings(precision: str, device: torch.device, flags: set[str] | None = None) -> list[str]:
    """What a training run in `precision` on `device` should be told before it starts: for "bf16", that it trained
    worse than float32 in its online test, and, on a CPU whose flags (`flags`, default `cpu_flags()`) show no native
    bfloat16, that oneDNN emulates it there."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not one of {list(PRECISIONS)}")
    if precision == "fp32":
        return []
    out = ["sdqn.precision=bf16: its online test in bfloat16 (MVP drag, 500 env steps) evaluated 9.7 pp below a "
           "float32 run of the same recipe, seed and code (docs/training.md, learner precision); use it for speed "
           "probes, and compare against a float32 run before reporting results"]
    if device.type == "cpu":
        flags = cpu_flags() if flags is None else flags
        if flags is not None and not flags & set(BF16_CPU_FLAGS):
            out.append(f"this CPU has none of {list(BF16_CPU_FLAGS)}: oneDNN emulates bfloat16 and the update is "
                       "probably slower than in float32 (measure: bench/learning_speed.py --quick --networks-only)")
    return out


@dataclass(frozen=True)
class SdqnConfig:
    """Learning hyper-parameters (the paper is silent on most; docs/training.md says why each was chosen)."""

    gamma: float = 0.5
    """Discount between top-level steps (0 between sub-actions, by construction)."""
    learning_rate: float = 1e-4
    batch_size: int = 32
    target_update_every: int = 100
    """Copy the online network into the target network every this many updates."""
    reward_scale: float = 10.0
    """The paper scales rewards by 10."""
    huber_delta: float = 1.0
    grad_clip_norm: float = 10.0
    reward: str = "coverage"
    """What a step earns (`REWARDS`): "coverage", the paper's C(s')/C_max, or "coverage_change",
    (C(s') - C(s))/C_max as FlingBot uses (the shipped recipes use it)."""
    precision: str = "fp32"
    """The learners' arithmetic in an update (`PRECISIONS`): "fp32", or "bf16": the convolutions and matrix products
    of the forward and backward passes in bfloat16 under `torch.autocast` (`learner_autocast`), while the weights,
    Adam's state, the Q-value heads, the TD target's values and the loss stay float32. Faster on CPUs with
    AVX-512 BF16 and on GPUs with bfloat16 (bench/learning_speed.py); acting and evaluation are float32 either way.
    Its one online run trained worse than float32 (`precision_warnings`), so the recipes use fp32."""

    def __post_init__(self) -> None:
        if self.reward not in REWARDS:
            raise ValueError(f"sdqn.reward = {self.reward!r} is not one of {sorted(REWARDS)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"sdqn.precision = {self.precision!r} is not one of {list(PRECISIONS)}")
        checks = {"gamma": (0.0, 0.999), "learning_rate": (1e-7, 1e-1), "reward_scale": (0.01, 1000.0),
                  "huber_delta": (1e-3, 100.0), "grad_clip_norm": (1e-3, 1e4)}
        for name, (lo, hi) in checks.items():
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"sdqn.{name} = {value} must be in [{lo}, {hi}]")
        if not 1 <= self.batch_size <= 4096:
            raise ValueError(f"sdqn.batch_size = {self.batch_size} must be in [1, 4096]")
        if not 1 <= self.target_update_every <= 100_000:
            raise ValueError(f"sdqn.target_update_every = {self.target_update_every} must be in [1, 100000]")


def choose_device(preference: str | None = None) -> torch.device:
    """`preference` if given ("cpu", "cuda", "cuda:1"), else CUDA when available, else the CPU."""
    if preference:
        device = torch.device(preference)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device {preference!r} requested but CUDA is not available; use 'cpu'")
        return device
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


@dataclass
class GreedyChoice:
    """Greedy sub-actions for a batch and the Q-maps they came from."""

    pick_uv: torch.Tensor
    """(B, 2) int64 (u, v)."""
    place_uv: torch.Tensor
    theta: torch.Tensor
    """(B,) int64."""
    q_pick: torch.Tensor
    """(B, D, D) masked Q1."""
    q_place: torch.Tensor
    q_theta: torch.Tensor
    """(B, K)."""

    @property
    def value(self) -> torch.Tensor:
        """(B,) max Q3."""
        return self.q_theta.max(dim=1).values


def _argmax_uv(q: torch.Tensor) -> torch.Tensor:
    side = q.shape[-1]
    flat = q.flatten(1).argmax(dim=1)
    return torch.stack([flat % side, flat // side], dim=1)


def _distance_mask(uv: torch.Tensor, side: int, radius_px: int) -> torch.Tensor:
    """(B, D, D) bool: pixels at least `radius_px` from each (u, v)."""
    r = torch.arange(side, device=uv.device)
    du = r[None, None, :] - uv[:, 0, None, None]
    dv = r[None, :, None] - uv[:, 1, None, None]
    return du * du + dv * dv >= radius_px * radius_px


def greedy(net: QdpNet, gray: torch.Tensor, pick_mask: torch.Tensor, workspace_mask: torch.Tensor,
           min_place_distance_px: int = 0, place_region: torch.Tensor | None = None) -> GreedyChoice:
    """Sequential argmax on (B, 1, D, D) images; masks (B, D, D) bool. An empty pick mask falls back to the
    workspace (there must be somewhere to act). `place_region` (B, D, D) bool: where places may go instead of
    the whole workspace (a deployment restriction; training never passes it)."""
    empty = ~pick_mask.flatten(1).any(dim=1)
    pick_mask = torch.where(empty[:, None, None], workspace_mask, pick_mask)
    picked = net.pick(gray)
    q1 = picked.q_pick.masked_fill(~pick_mask, NEG_INF)
    pick_uv = _argmax_uv(q1)
    w, q2_raw = net.place(gray, picked, crop_at(gray, pick_uv, net.cfg.crop_px), pick_uv)
    place_mask = workspace_mask if place_region is None else place_region
    if min_place_distance_px > 0:
        place_mask = place_mask & _distance_mask(pick_uv, gray.shape[-1], min_place_distance_px)
    q2 = q2_raw.masked_fill(~place_mask, NEG_INF)
    place_uv = _argmax_uv(q2)
    q3 = net.theta(gray, picked, w, q2_raw, pick_uv, place_uv)
    return GreedyChoice(pick_uv, place_uv, q3.argmax(dim=1), q1, q2, q3)


@torch.no_grad()
def q3_at(net: QdpNet, gray: torch.Tensor, pick_uv: torch.Tensor, place_uv: torch.Tensor) -> torch.Tensor:
    """(B, K) Q3 of every theta at the given (B, 2) pick and place pixels (u, v) of (B, 1, D, D) images: the
    theta-net as `greedy` runs it, with the pick and place given instead of chosen."""
    picked = net.pick(gray)
    w, q2 = net.place(gray, picked, crop_at(gray, pick_uv, net.cfg.crop_px), pick_uv)
    return net.theta(gray, picked, w, q2, pick_uv, place_uv)


class SdqnLearner:
    """Online and target QDP-Nets, the optimiser and the update."""

    def __init__(self, net_config: NetConfig, config: SdqnConfig, device: torch.device, seed: int = 0,
                 min_place_distance_px: int = 0, channels_last: bool = True, stem_maps: bool = True) -> None:
        """`channels_last` (`training_layout`) and `stem_maps` (`q_values`) choose how, not what, the learner
        computes; bench/learning_speed.py times each against its alternative."""
        torch.manual_seed(seed)
        self.stem_maps = stem_maps
        self.net_config, self.config, self.device = net_config, config, device
        self.min_place_distance_px = min_place_distance_px
        self.net = training_layout(QdpNet(net_config), device, channels_last)
        self.target = copy.deepcopy(self.net).eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        self.updates = 0

    def td_target(self, batch: Batch) -> torch.Tensor:
        """(B,) y = scale r + gamma (1 - done) max Q3'(s', greedy')."""
        dev = self.device
        with torch.no_grad():
            nxt = greedy(self.target, torch.as_tensor(batch.next_gray, device=dev)[:, None],
                         torch.as_tensor(batch.next_pick_mask, device=dev),
                         torch.as_tensor(batch.next_workspace_mask, device=dev), self.min_place_distance_px)
            reward = torch.as_tensor(batch.reward, device=dev) * self.config.reward_scale
            done = torch.as_tensor(batch.done, device=dev)
            return reward + self.config.gamma * (1.0 - done) * nxt.value

    def q_values(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B,) Q1, Q2, Q3 of the stored sub-actions under the online network. With `stem_maps`, Q1 and Q2 are read
        off the maps at the stem's resolution (`value_at_upsampled`): the loss needs one pixel of each, not the
        up-sampled maps, and skipping them and their backward makes an update about 7 % faster."""
        dev = self.device
        gray = torch.as_tensor(batch.gray, device=dev)[:, None]
        pick = torch.as_tensor(batch.pick_uv, device=dev)
        place = torch.as_tensor(batch.place_uv, device=dev)
        theta = torch.as_tensor(batch.theta, device=dev)
        full = not self.stem_maps
        picked = self.net.pick(gray, upsample=full)
        w, q2 = self.net.place(gray, picked, crop_at(gray, pick, self.net_config.crop_px), pick, upsample=full)
        q3 = self.net.theta(gray, picked, w, q2, pick, place)
        stride = 1 if full else self.net_config.stem_stride
        return (in_float32(lambda q: value_at_upsampled(q, pick, stride), picked.q_pick),
                in_float32(lambda q: value_at_upsampled(q, place, stride), q2), q3.gather(1, theta[:, None])[:, 0])

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step on `batch`; returns the loss terms and mean Q-values."""
        self.net.train()
        with learner_autocast(self.device, self.config.precision):
            y = self.td_target(batch)
            q1, q2, q3 = self.q_values(batch)
        delta = self.config.huber_delta
        losses = [F.huber_loss(q, y, delta=delta) for q in (q1, q2, q3)]
        loss = sum(losses)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip_norm)
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.config.target_update_every == 0:
            self.sync_target()
        return {"loss": loss.item(), "loss_pick": losses[0].item(), "loss_place": losses[1].item(),
                "loss_theta": losses[2].item(), "q_pick": q1.mean().item(), "q_place": q2.mean().item(),
                "q_theta": q3.mean().item(), "target": y.mean().item(), "grad_norm": float(grad_norm)}

    def sync_target(self) -> None:
        self.target.load_state_dict(self.net.state_dict())


def epsilon_at(step: int, start: float, end: float, decay_steps: int) -> float:
    """Linear decay from `start` to `end` over `decay_steps` environment steps, then `end`."""
    if decay_steps <= 0:
        return end
    frac = min(max(step, 0) / decay_steps, 1.0)
    return float(start + (end - start) * frac)


def to_tensor_image(gray: np.ndarray, device: torch.device) -> torch.Tensor:
    """(D, D) or (B, D, D) float32 -> (B, 1, D, D) tensor."""
    arr = np.asarray(gray, np.float32)
    if arr.ndim == 2:
        arr = arr[None]
    return torch.as_tensor(arr, device=device)[:, None]
