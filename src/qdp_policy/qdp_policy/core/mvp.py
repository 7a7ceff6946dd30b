"""The MVP baseline as FlingBot defines it: a spatial value network over rotated and scaled copies of the image.

The observation (downsampled to 64 x 64, as FlingBot's input) is warped by each of 12 rotations x 5 scales
about the image centre; one fully convolutional network gives a value map for every copy. The action is the
pixel of highest value over all copies: its pixel, mapped back, is the pick; the place lies a fixed
`place_offset_px` "up" the warped image, so the rotation sets the direction and the scale the distance
(distance in the original image = offset / scale). Candidates are tried in falling value until one is a
valid pick (on the cloth, its place inside the workspace). The primitive's parameters are fixed (the paper:
the median of the values QDP proposes).

Training uses the SDQN's procedure (Huber loss on r * scale + gamma * max V'(s'), target network, replay,
epsilon-greedy); the max over s' uses `target_transforms` random copies of the 60 (the full 60 per sample
would cost 60 network passes per next state), which is a stated approximation.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from qdp_perception.core.cloth_view import Observation
from qdp_policy.core.actions import ActionSpec
from qdp_policy.core.nets import NetConfig, _Decoder, _Encoder, training_layout
from qdp_policy.core.observation import background_gray, pick_point_m, place_point_m
from qdp_policy.core.replay import Batch
from qdp_policy.core.sdqn import learner_autocast


@dataclass(frozen=True)
class MvpConfig:
    image_side_px: int = 64
    rotations: int = 12
    scales: tuple[float, ...] = (0.75, 1.0, 1.5, 2.0, 3.0)
    place_offset_px: int = 16
    """Pick-to-place distance in the warped 64 px image (16 px = 0.30 m at scale 1 in the default view)."""
    channels: tuple[int, ...] = (16, 32, 64)
    max_candidates: int = 20_000
    """On-cloth candidates tried at most (in falling value) before giving up on the state."""
    target_transforms: int = 8
    theta_value: float = 0.2
    """The fixed value of the action's parameter (the paper's MVP: h = 0.2 m, t = 10 s, v = 0.1 m/s)."""

    def __post_init__(self) -> None:
        if self.rotations < 1 or not self.scales or any(s <= 0 for s in self.scales):
            raise ValueError(f"mvp: rotations {self.rotations} must be >= 1 and scales {self.scales} positive")

    @property
    def transforms(self) -> list[tuple[float, float]]:
        """(rotation [deg], scale) of every copy."""
        return [(360.0 * r / self.rotations, s) for r in range(self.rotations) for s in self.scales]


def theta_index(spec: ActionSpec, value: float) -> int:
    """Index of `value` in the spec's parameter values (ValueError naming the allowed ones)."""
    for i, v in enumerate(spec.values):
        if abs(v - value) < 1e-9:
            return i
    raise ValueError(f"mvp.theta_value = {value} is not one of {spec.parameter}'s values {list(spec.values)}")


class MvpNet(nn.Module):
    """FCN value map (B, 1, D, D) -> (B, D, D): a small U-Net."""

    def __init__(self, cfg: MvpConfig) -> None:
        super().__init__()
        net_cfg = NetConfig(image_side_px=cfg.image_side_px, channels=cfg.channels, stem_stride=1, crop_px=8,
                            crop_channels=(4,))
        self.encoder = _Encoder(net_cfg)
        self.decoder = _Decoder(net_cfg, cfg.channels[-1], skips=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = self.encoder(x)
        return self.decoder(feats[-1], feats)


def warp_matrix(side_px: int, angle_deg: float, scale: float) -> np.ndarray:
    c = (side_px - 1) / 2.0
    return cv2.getRotationMatrix2D((c, c), angle_deg, scale)


def warp(image: np.ndarray, angle_deg: float, scale: float, nearest: bool = False, border: float = 0.0) -> np.ndarray:
    side = image.shape[0]
    src = image.astype(np.uint8) if image.dtype == bool else image
    out = cv2.warpAffine(src, warp_matrix(side, angle_deg, scale), (side, side),
                         flags=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR, borderValue=border)
    return out.astype(bool) if image.dtype == bool else out


def unwarp_pixel(uv: tuple[float, float], side_px: int, angle_deg: float, scale: float) -> tuple[float, float]:
    inv = cv2.invertAffineTransform(warp_matrix(side_px, angle_deg, scale))
    u, v = inv @ np.array([uv[0], uv[1], 1.0])
    return float(u), float(v)


class NoValidAction(ValueError):
    """No candidate is a valid pick-and-place: the episode cannot go on from this state."""


@dataclass(frozen=True)
class MvpAction:
    transform: int
    pick_uv_warped: tuple[int, int]
    pick_uv: tuple[int, int]
    """In the observation's D x D pixels."""
    place_uv: tuple[int, int]
    goal: object
    random: bool
    warped_gray: np.ndarray


def downsample(obs: Observation, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gray, pick mask, workspace mask) at `side` px."""
    gray = cv2.resize(obs.gray, (side, side), interpolation=cv2.INTER_AREA)
    pm = cv2.resize(obs.pick_mask().astype(np.uint8), (side, side), interpolation=cv2.INTER_NEAREST).astype(bool)
    ws = cv2.resize(obs.workspace_mask.astype(np.uint8), (side, side), interpolation=cv2.INTER_NEAREST).astype(bool)
    return gray, pm, ws


class MvpPolicy:
    """MVP acting: value maps over the 60 copies, best valid candidate first."""

    def __init__(self, net: MvpNet, cfg: MvpConfig, spec: ActionSpec, theta_index: int, device: torch.device):
        self.net, self.cfg, self.spec, self.theta_index, self.device = net, cfg, spec, theta_index, device

    def warped_stack(self, gray: np.ndarray) -> np.ndarray:
        border = background_gray(gray)
        return np.stack([warp(gray, a, s, border=border) for a, s in self.cfg.transforms])

    @torch.no_grad()
    def values(self, gray: np.ndarray) -> np.ndarray:
        """(T, d, d) value maps of the warped copies of a (d, d) image."""
        stack = torch.as_tensor(self.warped_stack(gray), device=self.device)[:, None]
        self.net.eval()
        return self.net(stack).cpu().numpy()

    def _candidate(self, obs: Observation, k: int, uv_w: tuple[int, int], pick_mask: np.ndarray,
                   full_pick_mask: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]] | None:
        d, side = self.cfg.image_side_px, obs.side_px
        angle, scale = self.cfg.transforms[k]
        pu, pv = unwarp_pixel(uv_w, d, angle, scale)
        qu, qv = unwarp_pixel((uv_w[0], uv_w[1] - self.cfg.place_offset_px), d, angle, scale)
        if not (0 <= round(pu) < d and 0 <= round(pv) < d and pick_mask[round(pv), round(pu)]):
            return None
        f = side / d
        pick = (int(np.clip((pu + 0.5) * f, 0, side - 1)), int(np.clip((pv + 0.5) * f, 0, side - 1)))
        place = (int(np.floor((qu + 0.5) * f)), int(np.floor((qv + 0.5) * f)))
        if not (0 <= place[0] < side and 0 <= place[1] < side and obs.workspace_mask[place[1], place[0]]):
            return None
        if not full_pick_mask[pick[1], pick[0]]:  # at the cloth's edge a 64 px cloth pixel is partly table
            return None
        return pick, place

    def act(self, obs: Observation, rng: np.random.Generator, epsilon: float = 0.0) -> MvpAction:
        """The best valid candidate (or, with probability `epsilon`, a random valid one).

        As FlingBot masks its value maps with the cloth mask, only pixels on the cloth in their warped copy are
        candidates; they are tried in falling value (or random order) until the place also lies in the workspace.
        NoValidAction if none of them does (no cloth visible in reach).
        """
        gray, pm, _ = downsample(obs, self.cfg.image_side_px)
        full_pm = obs.pick_mask()
        d = self.cfg.image_side_px
        on_cloth = np.stack([warp(pm, a, s, nearest=True) for a, s in self.cfg.transforms])
        flat = np.flatnonzero(on_cloth)
        random = bool(rng.random() < epsilon)
        if random:
            flat = rng.permutation(flat)
        else:
            flat = flat[np.argsort(self.values(gray).ravel()[flat], kind="stable")[::-1]]
        for i in flat[: self.cfg.max_candidates].tolist():
            k, v, u = i // (d * d), (i // d) % d, i % d
            found = self._candidate(obs, k, (u, v), pm, full_pm)
            if found is not None:
                pick, place = found
                angle, scale = self.cfg.transforms[k]
                warped = warp(gray, angle, scale, border=background_gray(gray))
                goal = self.spec.goal(pick_point_m(obs, pick), place_point_m(obs, place), self.theta_index)
                return MvpAction(k, (u, v), pick, place, goal, random, warped)
        raise NoValidAction(f"MVP found no valid pick among {min(len(flat), self.cfg.max_candidates)} on-cloth "
                            f"candidates of {len(self.cfg.transforms)} warped copies (no cloth in reach, or every "
                            "place would leave the workspace)")


class MvpLearner:
    """Online/target MVP networks and the TD update (shared procedure with the SDQN)."""

    def __init__(self, cfg: MvpConfig, gamma: float, lr: float, reward_scale: float, target_update_every: int,
                 device: torch.device, seed: int = 0, channels_last: bool = True, precision: str = "fp32") -> None:
        """`precision`: the update's arithmetic, as `SdqnConfig.precision` (the SDQN's training procedure)."""
        torch.manual_seed(seed)
        learner_autocast(device, precision)  # refuses an unknown precision here, not at the first update
        self.precision = precision
        self.cfg, self.gamma, self.reward_scale = cfg, gamma, reward_scale
        self.target_update_every, self.device = target_update_every, device
        self.net = training_layout(MvpNet(cfg), device, channels_last)
        self.target = copy.deepcopy(self.net).eval()
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.updates = 0
        self.rng = np.random.default_rng(seed)

    def sync_target(self) -> None:
        """The target network := the online one (after loading weights into the online network)."""
        self.target.load_state_dict(self.net.state_dict())

    def update(self, batch: Batch) -> dict[str, float]:
        """One step on a replay batch of MVP transitions: `gray` the warped copy acted on (B, d, d), `pick_uv`
        (B, 2) in it, `next_gray` and `next_pick_mask` the next images (B, d, d); returns {"loss": ...}."""
        dev, cfg = self.device, self.cfg
        warped, pick_uv, reward, done = batch.gray, batch.pick_uv, batch.reward, batch.done
        next_gray, next_pick_mask = batch.next_gray, batch.next_pick_mask
        with torch.no_grad():
            ks = self.rng.choice(len(cfg.transforms), size=cfg.target_transforms, replace=False)
            copies, masks = [], []
            for img, pm in zip(next_gray, next_pick_mask):
                for k in ks:
                    a, s = cfg.transforms[k]
                    copies.append(warp(img, a, s))
                    masks.append(warp(pm, a, s, nearest=True))
            with learner_autocast(dev, self.precision):
                v = self.target(torch.as_tensor(np.stack(copies), device=dev)[:, None])
            mask = torch.as_tensor(np.stack(masks), device=dev)
            v = v.masked_fill(~mask, -1e9).flatten(1).max(dim=1).values.view(len(next_gray), -1).max(dim=1).values
            v = torch.where(v < -1e8, torch.zeros_like(v), v)  # no cloth visible in any copy: no bootstrap
            y = torch.as_tensor(reward, device=dev) * self.reward_scale + self.gamma * (
                1 - torch.as_tensor(done, device=dev)) * v
        self.net.train()
        with learner_autocast(dev, self.precision):
            q = self.net(torch.as_tensor(warped, device=dev)[:, None])
        uv = torch.as_tensor(pick_uv, device=dev)
        q_sel = q[torch.arange(q.shape[0], device=dev), uv[:, 1], uv[:, 0]]
        loss = F.huber_loss(q_sel, y)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.target_update_every == 0:
            self.sync_target()
        return {"loss": loss.item()}
