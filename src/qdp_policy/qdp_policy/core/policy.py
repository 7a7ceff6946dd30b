"""Acting with a QDP-Net on an Observation: epsilon-greedy for training, rotation search for evaluation.

Training rotates the observation by a random angle at each step (the paper's augmentation) and stores the
transition in the rotated frame. Evaluation rotates the image over 0-180 degrees in 15 degree steps and acts
in the rotation whose best pick Q-value is highest; a pick that misses the cloth in the depth image is
corrected to a cloth pixel within `pick_correction_px`. Given a goal check (`goal_problem` of the
primitives), a greedy place whose planned motion would be rejected (the dynamic semicircle's end at the edge
of the reach) is replaced by the next-best place of the same Q-map, up to `MAX_PLACE_TRIES`: a rejected goal
moves nothing, so a deterministic policy would otherwise send it again on the unchanged image.
A deployment floor on the pick-to-place distance (`min_move_m`, 0 = none) masks the places nearer the pick
before the place argmax; a deployment margin (`place_margin_m`, 0 = none) masks the places nearer the workspace's
edge than it. The pick is unchanged by either; theta is chosen from the unmasked Q2, as in training.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from qdp_common.core.camera import Camera
from qdp_perception.core.cloth_view import Observation
from qdp_policy.core.actions import MAX_MIN_MOVE_M, MAX_PLACE_MARGIN_M, ActionSpec
from qdp_policy.core.nets import QdpNet
from qdp_policy.core.observation import (
    RotatedView,
    angles_deg,
    correct_pick,
    pick_point_m,
    place_point_m,
    rotate,
    unrotate_pixel,
)
from qdp_policy.core.sdqn import NEG_INF, greedy, to_tensor_image
from qdp_primitives.core.primitives import PrimitiveGoal

PICK_CORRECTION_PX = 10
MAX_PLACE_TRIES = 64
"""Places tried, in falling Q2, when the greedy one's goal would be rejected."""

GoalCheck = Callable[[PrimitiveGoal], "str | None"]
"""Why a goal would be rejected, or None (qdp_primitives.core.primitives.goal_problem with its config)."""


@dataclass(frozen=True)
class Action:
    """One chosen top-level action, in the rotated frame it was chosen in and in the observation's frame."""

    angle_deg: float
    pick_uv_rot: tuple[int, int]
    place_uv_rot: tuple[int, int]
    theta: int
    pick_uv: tuple[int, int]
    """Pick pixel in the unrotated observation (after the depth correction)."""
    place_uv: tuple[int, int]
    pick_m: np.ndarray
    """(3,) world [m]."""
    place_m: np.ndarray
    goal: PrimitiveGoal
    random: bool
    """The whole action drawn at random (epsilon)."""
    q_pick: np.ndarray | None = None
    """(D, D) float32 Q1 of the rotated view (masked pixels at -1e9); None for a random action."""
    q_place: np.ndarray | None = None
    q_theta: np.ndarray | None = None
    """(K,) float32."""
    gray_rot: np.ndarray | None = None
    """(D, D) float32: the image the action was chosen on (what replay stores)."""
    theta_random: bool = False
    """Theta alone drawn at random with the greedy pick and place (`theta_epsilon`)."""


def _table_px(camera: Camera, length_m: float) -> float:
    """`length_m` on the table in `camera`'s pixels (its height above the table and focal length)."""
    return length_m * camera.intrinsics.fx_px / camera.T_world_cam[2, 3]


def _check_deployment_m(name: str, value, largest_m: float, off: str) -> float:
    """`value` as a float when it is a number from 0 to `largest_m` [m], else ValueError naming `name`."""
    if not (isinstance(value, (int, float)) and 0.0 <= value <= largest_m):
        raise ValueError(f"{name} must be a number from 0 to {largest_m} m (0 = {off}), got {value!r}")
    return float(value)


def min_place_distance_px(camera: Camera, spec: ActionSpec, min_distance_m: float, min_move_m: float = 0.0) -> int:
    """Pixels of `camera`'s view the place must keep from the pick, measured on the table: the dynamic
    semicircle's minimum chord `min_distance_m` for the dynamic primitive, and for every primitive the floor
    `min_move_m` (a deployment choice, 0 = none); 0 when neither applies."""
    floor_m = max(min_distance_m if spec.primitive == "dynamic" else 0.0, min_move_m)
    if floor_m <= 0.0:
        return 0
    return int(np.ceil(_table_px(camera, floor_m))) + 1


def place_region(workspace_mask: np.ndarray, camera: Camera, margin_m: float) -> np.ndarray:
    """(D, D) bool: the workspace pixels at least `margin_m` (on the table) inside its edge, by eroding the mask
    with a disc of that radius in `camera`'s pixels; the mask itself when the margin is 0. ValueError when
    nothing is left (a margin this camera and workspace cannot keep)."""
    if margin_m <= 0.0:
        return workspace_mask
    radius = int(round(_table_px(camera, margin_m)))
    if radius <= 0:
        return workspace_mask
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    region = cv2.erode(workspace_mask.astype(np.uint8), disc, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    if not region.any():
        raise ValueError(f"a place margin of {margin_m:g} m ({radius} px) leaves no place in the workspace's "
                         f"{int(workspace_mask.sum())} px: use a smaller place_margin_m")
    return region


class QdpPolicy:
    """A QDP-Net plus its action spec, acting on observations."""

    def __init__(self, net: QdpNet, spec: ActionSpec, device: torch.device, min_dynamic_distance_m: float = 0.04,
                 min_move_m: float = 0.0, place_margin_m: float = 0.0):
        """`min_move_m`: places nearer the pick than this [m] are not considered, for every primitive (0 = the
        policy as trained). A deployment choice that training never uses; a 10 cm floor made the shipped
        policy slightly worse (README, "A floor on the pick-to-place distance"). `place_margin_m`: places
        nearer the workspace's edge than this [m] are not considered (0 = the policy as trained; also a
        deployment choice: README, "Places off the edge")."""
        self.min_move_m = _check_deployment_m("min_move_m", min_move_m, MAX_MIN_MOVE_M, "no floor")
        self.place_margin_m = _check_deployment_m("place_margin_m", place_margin_m, MAX_PLACE_MARGIN_M, "none")
        self.net, self.spec, self.device = net, spec, device
        self.min_dynamic_distance_m = min_dynamic_distance_m

    # --- greedy ------------------------------------------------------------------------------------------
    @torch.no_grad()
    def _greedy_views(self, views: list[RotatedView], min_px: int, camera: Camera):
        dev = self.device
        gray = to_tensor_image(np.stack([v.gray for v in views]), dev)
        pick_mask = torch.as_tensor(np.stack([v.pick_mask for v in views]), device=dev)
        ws_mask = torch.as_tensor(np.stack([v.workspace_mask for v in views]), device=dev)
        region = None
        if self.place_margin_m > 0.0:
            region = torch.as_tensor(np.stack([place_region(v.workspace_mask, camera, self.place_margin_m)
                                               for v in views]), device=dev)
        self.net.eval()
        return greedy(self.net, gray, pick_mask, ws_mask, min_px, region)

    def act(self, obs: Observation, rng: np.random.Generator, epsilon: float = 0.0, angle_deg: float | None = None,
            rotations: int = 1, correct: bool = False, check: GoalCheck | None = None,
            theta_epsilon: float = 0.0) -> Action:
        """Choose an action. `angle_deg` None with rotations = 1: a random angle (training augmentation);
        rotations > 1: search 0-180 degrees and take the rotation with the highest pick Q-value. With
        `check`, a greedy goal it refuses gives way to the next-best valid place (see the module doc).
        `epsilon`: the chance of a random action (pick, place and theta drawn together). `theta_epsilon`: the
        chance, when the action is greedy, that theta alone is drawn uniformly with the greedy pick and place
        (per-sub-action exploration: a value is tried where the pick and place are good; 0 = none, and then no
        random number is drawn for it)."""
        min_px = min_place_distance_px(obs.camera, self.spec, self.min_dynamic_distance_m, self.min_move_m)
        if rotations > 1:
            angles = angles_deg(rotations)
        else:
            angles = (float(rng.uniform(0.0, 360.0)) if angle_deg is None else float(angle_deg),)
        if rng.random() < epsilon:
            return self._random(obs, rotate(obs, angles[0]), rng, min_px)
        views = [rotate(obs, a) for a in angles]
        best = self._greedy_views(views, min_px, obs.camera)
        k = int(best.q_pick.flatten(1).max(dim=1).values.argmax()) if len(views) > 1 else 0
        pick_rot = (int(best.pick_uv[k, 0]), int(best.pick_uv[k, 1]))
        place_rot = (int(best.place_uv[k, 0]), int(best.place_uv[k, 1]))
        q_pick, q_place, q_theta = (best.q_pick[k].cpu().numpy(), best.q_place[k].cpu().numpy(),
                                    best.q_theta[k].cpu().numpy())
        theta = int(best.theta[k])
        theta_random = theta_epsilon > 0.0 and rng.random() < theta_epsilon
        if theta_random:
            theta = int(rng.integers(self.spec.num_values))
        action = self._finish(obs, views[k], pick_rot, place_rot, theta, False, correct, q_pick, q_place, q_theta)
        if theta_random:
            action = dataclasses.replace(action, theta_random=True)
        if check is None or check(action.goal) is None:
            return action
        order = np.argsort(-q_place, axis=None, kind="stable")[1 : MAX_PLACE_TRIES + 1]
        for flat in order:
            v, u = np.unravel_index(int(flat), q_place.shape)
            if q_place[v, u] <= NEG_INF / 2:  # masked: outside the (place) region or too near the pick
                break
            other = self._finish(obs, views[k], pick_rot, (int(u), int(v)), theta, False, correct, q_pick, q_place,
                                 q_theta)
            if check(other.goal) is None:
                return dataclasses.replace(other, theta_random=theta_random)
        return action  # none valid: the executor rejects it and says why

    def _random(self, obs: Observation, view: RotatedView, rng: np.random.Generator, min_px: int) -> Action:
        """Uniform pick on the cloth, uniform place in the workspace, uniform theta."""
        pick_pool = view.pick_mask if view.pick_mask.any() else view.workspace_mask
        rows, cols = np.nonzero(pick_pool)
        i = int(rng.integers(rows.size))
        pick_rot = (int(cols[i]), int(rows[i]))
        place_pool = place_region(view.workspace_mask, obs.camera, self.place_margin_m).copy()
        if min_px > 0:
            vv, uu = np.mgrid[: place_pool.shape[0], : place_pool.shape[1]]
            place_pool &= (uu - pick_rot[0]) ** 2 + (vv - pick_rot[1]) ** 2 >= min_px**2
        rows, cols = np.nonzero(place_pool)
        j = int(rng.integers(rows.size))
        theta = int(rng.integers(self.spec.num_values))
        return self._finish(obs, view, pick_rot, (int(cols[j]), int(rows[j])), theta, True, False)

    def _finish(self, obs: Observation, view: RotatedView, pick_rot: tuple[int, int], place_rot: tuple[int, int],
                theta: int, random: bool, correct: bool, q_pick=None, q_place=None, q_theta=None) -> Action:
        side = obs.side_px
        pick = unrotate_pixel(pick_rot, side, view.angle_deg)
        place = unrotate_pixel(place_rot, side, view.angle_deg)
        if correct:
            pick = correct_pick(pick, obs.pick_mask(), PICK_CORRECTION_PX) or pick
        pick = _nearest_true(pick, obs.workspace_mask)
        place = _nearest_true(place, obs.workspace_mask)
        pick_m, place_m = pick_point_m(obs, pick), place_point_m(obs, place)
        return Action(view.angle_deg, pick_rot, place_rot, theta, pick, place, pick_m, place_m,
                      self.spec.goal(pick_m, place_m, theta), random, q_pick, q_place, q_theta, view.gray)


def _nearest_true(uv: tuple[int, int], mask: np.ndarray) -> tuple[int, int]:
    """`uv` if mask holds there, else the nearest pixel where it does (rotation rounding can step outside)."""
    if mask[uv[1], uv[0]]:
        return uv
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        raise ValueError("the workspace is not visible in the policy's view: check the camera and workspace config")
    k = int(np.argmin((cols - uv[0]) ** 2 + (rows - uv[1]) ** 2))
    return int(cols[k]), int(rows[k])
