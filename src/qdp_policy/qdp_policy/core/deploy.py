"""What policy_node does between decisions, ROS-free: its parameters and the episode's bookkeeping.

An episode's goals are named `<episode_id>/<k>` (k = 000, 001, ...). The primitives node keeps the recent
statuses on a transient-local topic, so a restarted policy node rebuilds its progress from them
(`EpisodeProgress.on_status`): the goals that ended count as interactions done, a goal still running is
waited for; then it carries on with the next number.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from qdp_common.core.robot import JointNaming
from qdp_common.fields import bounded, check_bounds
from qdp_common.paths import repo_root
from qdp_policy.core.actions import MAX_MIN_MOVE_M, MAX_PLACE_MARGIN_M
from qdp_policy.core.stop import StopRule

ACCEPTED, REJECTED, RUNNING, SUCCEEDED, FAILED = range(5)
FINAL = (REJECTED, SUCCEEDED, FAILED)


@dataclass(frozen=True)
class PolicyNodeConfig:
    """policy_node's parameters (config/policy.yaml)."""

    checkpoint: str = "models/qdp_policy.pt"
    """Trained policy (relative paths are taken from the repository root, else the working directory)."""
    device: str = ""
    """Torch device ("" = cuda if available, else cpu)."""
    max_interactions: int = bounded(10, 1, 1000)
    """The episode ends after this many primitives (rejected ones count: the robot had its turn)."""
    target_coverage: float = bounded(0.95, 0.0, 1.01)
    """The episode ends early once the camera's coverage (qdp_perception.core.camera_coverage) reaches this."""
    cloth_flat_area_m2: float = bounded(0.0, 0.0, 4.0)
    """The flat cloth's area C_max that the camera's coverage is a fraction of [m^2]: the cloth's width x length, or
    qdp_common.core.coverage.covered_area_m2 of an image of it spread flat; 0 = the `episode` topic's cloth size
    (the sim's)."""
    stop_on_value: bool = True
    """End the episode when no move is expected to help: before a move whose Q3 (the greedy move's value under
    the coverage-change reward) is below `stop_q_threshold` (qdp_policy.core.stop). Needs a policy trained on
    the coverage-change reward."""
    stop_q_threshold: float = bounded(-2.06, -100.0, 100.0)
    """The value rule's threshold, in the training's scaled reward units; chosen for the shipped policy on training
    cloths (models/README.md: `qdp_compare results/stop_tuning --choose-stop-q`)."""
    history_wait_s: float = bounded(1.0, 0.0, 30.0)
    """Wall time given to the status history (transient local) to arrive before the first decision [s]."""
    exit_when_done: bool = True
    """Exit (code 0) when the episode ends, which ends a bring-up run."""
    min_move_m: float = bounded(0.0, 0.0, MAX_MIN_MOVE_M)
    """Places nearer the pick than this are not considered [m] (0 = the policy as trained; see
    qdp_policy.core.policy.QdpPolicy)."""
    place_margin_m: float = bounded(0.0, 0.0, MAX_PLACE_MARGIN_M)
    """Places nearer the workspace's edge than this are not considered [m] (0 = the policy as trained)."""
    image_pair_tolerance_s: float = bounded(0.01, 0.0, 0.5)
    """Colour and depth are one image when their stamps are this close [s] (nearest stamps win). A device stamps
    each stream itself (the sim's depth comes 4 ms after its colour); at the Kinect's 30 Hz, frames are 33 ms apart,
    so a tolerance under half of that never pairs a colour frame with the next frame's depth."""
    camera_calibration: str = ""
    """The camera's calibration file, whose T_base_camera places the camera in the robot's frame ("" =
    config/camera_calibration.yaml); its intrinsics and distortion come from `rgb/camera_info`."""
    self_filter: bool = True
    """Show the arm's pixels as bare table, from its `joint_states` and the robot model (RobotSelfFilter): the
    policy was trained on images without the arm, and the depth-based cloth mask takes the arm for cloth."""
    robot: JointNaming = field(default_factory=JointNaming)
    """The joint names of the robot's `joint_states` (`panda` or `fr3`)."""

    def __post_init__(self) -> None:
        check_bounds(self)

    def stop_rule(self) -> StopRule:
        """The episode's end: the budget, the target, the value rule when on."""
        return StopRule(self.max_interactions, self.target_coverage,
                        self.stop_q_threshold if self.stop_on_value else None)

    def checkpoint_path(self) -> Path:
        """The checkpoint as an absolute path."""
        path = Path(self.checkpoint)
        root = repo_root()
        if not path.is_absolute() and root is not None and (root / path).exists():
            return root / path
        return path.resolve()


@dataclass
class EpisodeProgress:
    """Goals of one episode: finished, in flight; what the next goal is called."""

    episode_id: str
    finished: dict[str, int] = field(default_factory=dict)
    """goal id -> final state."""
    in_flight: str | None = None
    last_final_ns: int = 0
    """Stamp of the latest final status of this episode [ns]: a decision needs an image after it."""

    def owns(self, goal_id: str) -> bool:
        """True for a goal of this episode."""
        return goal_id.startswith(f"{self.episode_id}/")

    @property
    def done(self) -> int:
        """Interactions that ended."""
        return len(self.finished)

    def next_goal_id(self) -> str:
        """Id of the next goal (numbered after every goal seen)."""
        numbers = [int(g.rsplit("/", 1)[1]) for g in [*self.finished, *([self.in_flight] if self.in_flight else [])]]
        return f"{self.episode_id}/{max(numbers, default=-1) + 1:03d}"

    def on_status(self, goal_id: str, state: int, stamp_ns: int) -> bool:
        """Take a status into account; True when it ended a goal of this episode."""
        if not self.owns(goal_id):
            return False
        if state in FINAL:
            if goal_id in self.finished:
                return False
            self.finished[goal_id] = state
            self.last_final_ns = max(self.last_final_ns, stamp_ns)
            if self.in_flight == goal_id:
                self.in_flight = None
            return True
        if goal_id not in self.finished:
            self.in_flight = goal_id
        return False
