"""Deploying a trained policy: checkpoint -> PolicyRunner -> Decision on a camera image.

This is what the policy node calls. It takes a camera image of any size (the Kinect's 1280 x 720 view or
the sim's 128 px render) with the camera it came from, builds the policy's observation (centred square,
resized to the network's input), searches 13 rotations and returns the action with its Q-maps.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from qdp_common.core.camera import Camera
from qdp_common.workspace import Workspace
from qdp_perception.core.cloth_view import ClothViewer, Observation, centre_square_slices
from qdp_policy.core.actions import ActionSpec
from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state, save_checkpoint
from qdp_policy.core.nets import NetConfig, QdpNet
from qdp_policy.core.policy import GoalCheck, QdpPolicy
from qdp_policy.core.sdqn import choose_device
from qdp_primitives.core.primitives import PrimitiveConfig, PrimitiveGoal, goal_problem

__all__ = ["CheckpointError", "Decision", "PolicyRunner", "write_untrained_checkpoint"]

EVAL_ROTATIONS = 13


@dataclass(frozen=True)
class Decision:
    """The chosen primitive goal with where it came from."""

    primitive: str
    pick_uv: tuple[int, int]
    """Pick pixel in the image given to `decide` [px]."""
    place_uv: tuple[int, int]
    pick_m: np.ndarray
    """(3,) world [m]."""
    place_m: np.ndarray
    lift_height_m: float
    duration_s: float
    mid_speed_mps: float
    policy_uv_pick: tuple[int, int]
    """Pick pixel in the policy's D x D view [px]."""
    policy_uv_place: tuple[int, int]
    q_pick: np.ndarray
    """(D, D) float32 Q1 in the policy's view, in the rotation that was chosen (masked pixels at -1e9)."""
    q_place: np.ndarray
    q_theta: np.ndarray
    """(K,) float32."""
    rotation_deg: float
    theta_index: int

    def goal(self) -> PrimitiveGoal:
        return PrimitiveGoal(primitive=self.primitive, pick_m=self.pick_m.copy(), place_m=self.place_m.copy(),
                             lift_height_m=self.lift_height_m, duration_s=self.duration_s,
                             mid_speed_mps=self.mid_speed_mps)


class PolicyRunner:
    """A loaded policy on a device, with its workspace; `decide` is deterministic."""

    def __init__(self, policy: QdpPolicy, workspace: Workspace, source: Path | None = None,
                 counters: dict[str, int] | None = None) -> None:
        self.policy, self.workspace, self.source = policy, workspace, source
        self.counters = counters or {}
        self.check: GoalCheck | None = None
        """Why a goal would be rejected, or None: with it a greedy place the primitives would refuse gives
        way to the next-best valid one (see qdp_policy.core.policy)."""
        self.viewer = ClothViewer(policy.net.cfg.image_side_px, workspace)
        """The policy's view of a camera image, the arm shown as bare table (qdp_perception.core.cloth_view)."""

    def check_with(self, primitives: PrimitiveConfig) -> PolicyRunner:
        """Check goals against `primitives` and this runner's workspace before deciding (approach from above
        the pick: the arm's position is not known here)."""
        self.check = functools.partial(goal_problem, config=primitives, workspace=self.workspace)
        return self

    @classmethod
    def from_checkpoint(cls, path: Path | str, device: str | None = None,
                        workspace: Workspace | None = None, min_move_m: float = 0.0,
                        place_margin_m: float = 0.0) -> PolicyRunner:
        """Load `path`; CheckpointError when it is missing, corrupt or does not fit its recorded config.
        `min_move_m`: the floor on the pick-to-place distance; `place_margin_m`: the margin between a place and
        the workspace's edge (QdpPolicy; 0 = the policy as trained)."""
        path = Path(path)
        dev = choose_device(device)
        payload = load_checkpoint(path, map_location=dev)
        net = QdpNet(payload["net_config"]).to(dev)
        load_net_state(net, payload["net"], path)
        net.eval()
        ws = workspace or Workspace()
        policy = QdpPolicy(net, payload["action"], dev, min_move_m=min_move_m, place_margin_m=place_margin_m)
        return cls(policy, ws, path, payload.get("counters"))

    @property
    def spec(self) -> ActionSpec:
        return self.policy.spec

    def observe(self, rgb: np.ndarray, depth_m: np.ndarray, camera: Camera, arm_q_rad: np.ndarray | None = None
                ) -> Observation:
        """The policy's view of one camera image (ClothViewer.observe). `arm_q_rad`: the arm's (7,) joint positions
        when the image was taken [rad]; its pixels are then shown as bare table, as the policy saw its training
        images. None: the image is used as is."""
        return self.viewer.observe(rgb, depth_m, camera, arm_q_rad)

    def decide(self, rgb: np.ndarray, depth_m: np.ndarray, camera: Camera, arm_q_rad: np.ndarray | None = None
               ) -> Decision:
        """The greedy action (13-rotation search, depth-corrected pick) for one camera image, seen as `observe`
        sees it."""
        side = self.policy.net.cfg.image_side_px
        obs = self.observe(rgb, depth_m, camera, arm_q_rad)
        action = self.policy.act(obs, np.random.default_rng(0), epsilon=0.0, rotations=EVAL_ROTATIONS, correct=True,
                                 check=self.check)
        rows, cols = centre_square_slices(camera.intrinsics.height_px, camera.intrinsics.width_px)
        scale = (cols.stop - cols.start) / side
        u0, v0 = cols.start, rows.start

        def to_full(uv: tuple[int, int]) -> tuple[int, int]:
            return int(u0 + (uv[0] + 0.5) * scale), int(v0 + (uv[1] + 0.5) * scale)

        params = action.goal
        return Decision(
            primitive=params.primitive, pick_uv=to_full(action.pick_uv), place_uv=to_full(action.place_uv),
            pick_m=action.pick_m, place_m=action.place_m, lift_height_m=params.lift_height_m,
            duration_s=params.duration_s, mid_speed_mps=params.mid_speed_mps, policy_uv_pick=action.pick_uv,
            policy_uv_place=action.place_uv, q_pick=action.q_pick, q_place=action.q_place, q_theta=action.q_theta,
            rotation_deg=action.angle_deg, theta_index=action.theta,
        )


def write_untrained_checkpoint(path: Path | str, primitive: str = "pick_and_place", seed: int = 0,
                               net_config: NetConfig | None = None) -> Path:
    """A randomly initialised policy in the checkpoint format (for tests and bring-up before training)."""
    from qdp_primitives.core.load import load_primitives_config  # deferred: brings pinocchio, needed only here

    spec = ActionSpec.for_primitive(primitive, load_primitives_config().primitives)
    cfg = dataclasses.replace(net_config or NetConfig(), num_theta=spec.num_values)
    torch.manual_seed(seed)
    net = QdpNet(cfg)
    return save_checkpoint(Path(path), net_state=net.state_dict(), net_config=cfg, action=spec,
                           counters={"env_steps": 0, "updates": 0})
