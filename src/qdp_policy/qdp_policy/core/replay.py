"""Replay buffer of SDQN transitions, stored compactly (uint8 images, bit-packed masks) in a ring.

A transition is (s, a_pick, a_place, a_theta, r, s', done) where s is the (possibly rotated) gray image
the action was chosen on, the actions are pixels of that image, and s' is the next (unrotated) image with
the masks the target needs to choose its greedy sub-actions. About 36 KB per transition at 128 px.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np


class Batch(NamedTuple):
    """A sampled batch, what every learner's `update` takes; images (B, D, D) float32 in [0, 1], masks (B, D, D)
    bool. An MVP transition's `gray` is the warped copy it acted on, `pick_uv` its pixel there, `theta` the copy's
    index and `place_uv` (0, 0)."""

    gray: np.ndarray
    pick_uv: np.ndarray
    """(B, 2) int64 (u, v)."""
    place_uv: np.ndarray
    theta: np.ndarray
    """(B,) int64."""
    reward: np.ndarray
    """(B,) float32, the step's unscaled reward as stored: `sdqn.reward` of the coverage before and after the step,
    C(s')/C_max or (C(s') - C(s))/C_max, computed when the transition was added."""
    next_gray: np.ndarray
    next_pick_mask: np.ndarray
    next_workspace_mask: np.ndarray
    done: np.ndarray
    """(B,) float32: 1 where s' is terminal (no bootstrap)."""


@dataclass
class Transition:
    gray: np.ndarray
    pick_uv: tuple[int, int]
    place_uv: tuple[int, int]
    theta: int
    reward: float
    next_gray: np.ndarray
    next_pick_mask: np.ndarray
    next_workspace_mask: np.ndarray
    done: bool


class ReplayBuffer:
    """Fixed-capacity ring buffer; `add` overwrites the oldest transition once full."""

    def __init__(self, capacity: int, side_px: int) -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity {capacity} must be >= 1")
        self.capacity, self.side_px = capacity, side_px
        packed = (side_px * side_px + 7) // 8
        self._gray = np.zeros((capacity, side_px, side_px), np.uint8)
        self._next_gray = np.zeros((capacity, side_px, side_px), np.uint8)
        self._next_pick = np.zeros((capacity, packed), np.uint8)
        self._next_ws = np.zeros((capacity, packed), np.uint8)
        self._pick = np.zeros((capacity, 2), np.int64)
        self._place = np.zeros((capacity, 2), np.int64)
        self._theta = np.zeros(capacity, np.int64)
        self._reward = np.zeros(capacity, np.float32)
        self._done = np.zeros(capacity, np.float32)
        self.size = 0
        self.next_index = 0
        self.total_added = 0

    def __len__(self) -> int:
        return self.size

    def add(self, t: Transition) -> None:
        d = self.side_px
        for name, img in (("gray", t.gray), ("next_gray", t.next_gray), ("next_pick_mask", t.next_pick_mask),
                          ("next_workspace_mask", t.next_workspace_mask)):
            if img.shape != (d, d):
                raise ValueError(f"transition {name} has shape {img.shape}, the buffer holds {d} x {d} images")
        if not np.isfinite(t.reward):
            raise ValueError(f"transition reward {t.reward!r} is not finite")
        i = self.next_index
        self._gray[i] = _to_u8(t.gray)
        self._next_gray[i] = _to_u8(t.next_gray)
        self._next_pick[i] = np.packbits(t.next_pick_mask.astype(bool).ravel())
        self._next_ws[i] = np.packbits(t.next_workspace_mask.astype(bool).ravel())
        self._pick[i], self._place[i], self._theta[i] = t.pick_uv, t.place_uv, t.theta
        self._reward[i], self._done[i] = t.reward, float(t.done)
        self.next_index = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.total_added += 1

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return self.gather(idx)

    def gather(self, idx: np.ndarray) -> Batch:
        d = self.side_px
        unpack = lambda a: np.unpackbits(a[idx], axis=1)[:, : d * d].reshape(-1, d, d).astype(bool)
        return Batch(
            gray=self._gray[idx].astype(np.float32) / 255.0, pick_uv=self._pick[idx].copy(),
            place_uv=self._place[idx].copy(), theta=self._theta[idx].copy(), reward=self._reward[idx].copy(),
            next_gray=self._next_gray[idx].astype(np.float32) / 255.0, next_pick_mask=unpack(self._next_pick),
            next_workspace_mask=unpack(self._next_ws), done=self._done[idx].copy(),
        )

    # --- persistence (resumable training) ----------------------------------------------------------------
    def save(self, path: Path) -> None:
        n = self.size
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, gray=self._gray[:n], next_gray=self._next_gray[:n], next_pick=self._next_pick[:n],
                 next_ws=self._next_ws[:n], pick=self._pick[:n], place=self._place[:n], theta=self._theta[:n],
                 reward=self._reward[:n], done=self._done[:n],
                 counters=np.array([self.next_index, self.total_added, self.side_px]))
        tmp.replace(path)

    def load(self, path: Path) -> None:
        with np.load(path) as data:
            next_index, total, side = (int(x) for x in data["counters"])
            if side != self.side_px:
                raise ValueError(f"{path}: replay images are {side} px, this buffer holds {self.side_px} px")
            n = min(len(data["reward"]), self.capacity)
            for dst, key in ((self._gray, "gray"), (self._next_gray, "next_gray"), (self._next_pick, "next_pick"),
                             (self._next_ws, "next_ws"), (self._pick, "pick"), (self._place, "place"),
                             (self._theta, "theta"), (self._reward, "reward"), (self._done, "done")):
                dst[:n] = data[key][:n]
        self.size, self.next_index, self.total_added = n, next_index % self.capacity, total


def _to_u8(gray: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(gray, np.float32) * 255.0), 0, 255).astype(np.uint8)
