"""Training configuration (config/train.yaml, `qdp_train: ros__parameters:`), loaded strictly."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from qdp_common.config import ConfigError, dataclass_from_dict, load_ros_yaml
from qdp_common.paths import config_dir
from qdp_franka_sim.core.config import SIZE_PRESETS, SimConfig
from qdp_franka_sim.core.load import load_sim_config
from qdp_policy.core.actions import ActionSpec
from qdp_policy.core.mvp import MvpConfig
from qdp_policy.core.nets import NetConfig
from qdp_policy.core.sdqn import SdqnConfig
from qdp_primitives.core.load import load_primitives_config
from qdp_primitives.core.primitives import PrimitiveConfig

NODE_NAME = "qdp_train"


@dataclass(frozen=True)
class ActionConfig:
    """Which primitive the policy drives and which of its parameters the theta-net learns."""

    primitive: str = "pick_and_place"
    """pick_and_place | drag | dynamic."""
    parameter: str = "lift_height_m"
    """lift_height_m | duration_s | mid_speed_mps (must belong to the primitive)."""
    fixed_duration_s: float = 10.0
    """Duration used where the duration is not learnt (P-n-P learning the height) [s]."""
    fixed_lift_height_m: float = 0.2
    """Height used where the height is not learnt (P-n-P learning the time) [m]."""

    def spec(self, primitives: PrimitiveConfig) -> ActionSpec:
        fixed: dict[str, float] = {}
        if self.primitive == "pick_and_place":
            other = "duration_s" if self.parameter == "lift_height_m" else "lift_height_m"
            fixed[other] = self.fixed_duration_s if other == "duration_s" else self.fixed_lift_height_m
        return ActionSpec.for_primitive(self.primitive, primitives, self.parameter, fixed)


@dataclass(frozen=True)
class SimOverrides:
    """Training-time changes to config/sim.yaml's physics (the README reports both settings)."""

    grid_per_edge: int = 12
    """Cloth vertices per edge (config/sim.yaml: 16)."""
    time_step_s: float = 0.0025
    """Physics step [s] (config/sim.yaml: 0.002)."""
    grasp_radius_m: float = 0.045
    """Fast-gripper grasp radius [m] (config/sim.yaml: 0.03). A 12 x 12 mesh of a 0.65 m cloth has 5.9 cm
    between vertices, so a pick between them can lie 4.2 cm from the nearest one while a real gripper
    would still close on cloth there."""


@dataclass(frozen=True)
class StartsConfig:
    """The training episodes' start distribution: each fresh cloth's size preset is drawn uniformly from
    `size_presets` and, with probability `folded_fraction`, the cloth starts flat with one corner folded over it
    (a fold kind drawn uniformly) instead of crumpled. The default (normal only, never folded) draws nothing: the
    sim config's own cloth, crumpled."""

    size_presets: tuple[str, ...] = ("normal",)
    """Names from qdp_franka_sim's SIZE_PRESETS (normal, large, towel, napkin, chequered_rag)."""
    folded_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not self.size_presets:
            raise ValueError(f"starts.size_presets is empty; name one or more of {sorted(SIZE_PRESETS)}")
        for name in self.size_presets:
            if name not in SIZE_PRESETS:
                raise ValueError(f"starts.size_presets: {name!r} is unknown; allowed: {sorted(SIZE_PRESETS)}")
        if not 0.0 <= self.folded_fraction <= 1.0:
            raise ValueError(f"starts.folded_fraction = {self.folded_fraction} must be in [0, 1]")

    def draw(self, rng):
        """The next episode's env.Start drawn with `rng`; None for the default (no number drawn)."""
        # deferred: the env brings pybullet, loaded only where episodes run
        from qdp_policy.core.env import Start
        from qdp_policy.core.parameter_runs import FOLD_KINDS

        if tuple(self.size_presets) == ("normal",) and self.folded_fraction == 0.0:
            return None
        preset = self.size_presets[int(rng.integers(len(self.size_presets)))]
        fold = FOLD_KINDS[int(rng.integers(len(FOLD_KINDS)))] if rng.random() < self.folded_fraction else None
        return Start(preset, fold)


MAX_WORKERS = 1024
"""The most environment workers one learner is given (a cluster's; the embedded Ray allows its cores)."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; recorded in every checkpoint."""

    method: str = "qdp"
    """qdp (the SDQN with QDP-Net) | mvp (the FlingBot MVP baseline, parameters fixed)."""
    seed: int = 0
    total_env_steps: int = 3000
    """Stop after this many environment steps (primitive executions)."""
    episode_steps: int = 10
    """Interactions per episode (the paper: 10)."""
    workers: int = 2
    """Environment workers (Ray actors, one CPU each): at most this machine's cores on the embedded Ray, up to
    MAX_WORKERS on a cluster (qdp_train --ray-address)."""
    warmup_env_steps: int = 64
    """Random steps collected before the first update."""
    updates_per_env_step: float = 4.0
    """Gradient updates (batch `sdqn.batch_size`) per collected environment step."""
    replay_capacity: int = 50_000
    epsilon_start: float = 1.0
    epsilon_end: float = 0.01
    epsilon_decay_env_steps: int = 1000
    """Linear decay from start to end over this many env steps (the paper: 20 000 of its 40 000)."""
    theta_epsilon: float = 0.0
    """The chance that a greedy action's theta alone is drawn uniformly, its pick and place kept (per-sub-action
    exploration, at a rate that does not fall with epsilon: a value is tried where the pick and place are good,
    for as long as the run lasts). 0 = the paper's joint exploration only. QDP only (MVP's theta is fixed)."""
    theta_branches: float = 0.0
    """The chance that an episode's first move is branched: the start is rebuilt from its seed (bit for bit, in the
    worker's world) and the move's pick and place run with every other theta value too, each stored as a transition
    of its own, so Q3 sees every value's outcome from the same state and place. Each branch is a primitive run
    and counts as an environment step; it is not part of the episode (which goes on from the chosen value's
    outcome). 0 = none. QDP only; the simulator's counterfactuals, which a real robot has not."""
    checkpoint_every_env_steps: int = 100
    weight_sync_every_updates: int = 20
    """Send the learner's weights to the workers this often."""
    device: str = ""
    """Learner device: "" picks CUDA when available, else the CPU."""
    torch_threads: int = 1
    """Threads per process for torch on the CPU."""
    action: ActionConfig = field(default_factory=ActionConfig)
    net: NetConfig = field(default_factory=NetConfig)
    sdqn: SdqnConfig = field(default_factory=SdqnConfig)
    sim: SimOverrides = field(default_factory=SimOverrides)
    starts: StartsConfig = field(default_factory=StartsConfig)
    mvp: MvpConfig = field(default_factory=MvpConfig)

    def __post_init__(self) -> None:
        if self.method not in ("qdp", "mvp"):
            raise ValueError(f"method = {self.method!r} is unknown; allowed: ['mvp', 'qdp']")
        positive = ("total_env_steps", "episode_steps", "workers", "replay_capacity", "checkpoint_every_env_steps",
                    "weight_sync_every_updates", "torch_threads")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} = {getattr(self, name)} must be >= 1")
        if not 0 <= self.updates_per_env_step <= 64:
            raise ValueError(f"updates_per_env_step = {self.updates_per_env_step} must be in [0, 64]")
        if not 0.0 <= self.epsilon_end <= self.epsilon_start <= 1.0:
            raise ValueError(f"epsilon_start {self.epsilon_start} / epsilon_end {self.epsilon_end} need "
                             f"0 <= end <= start <= 1")
        if not 0.0 <= self.theta_epsilon <= 1.0:
            raise ValueError(f"theta_epsilon = {self.theta_epsilon} must be in [0, 1]")
        if self.theta_epsilon > 0.0 and self.method != "qdp":
            raise ValueError(f"theta_epsilon = {self.theta_epsilon} needs method qdp: {self.method}'s parameter is "
                             f"fixed (set theta_epsilon: 0)")
        if not 0.0 <= self.theta_branches <= 1.0:
            raise ValueError(f"theta_branches = {self.theta_branches} must be in [0, 1]")
        if self.theta_branches > 0.0 and self.method != "qdp":
            raise ValueError(f"theta_branches = {self.theta_branches} needs method qdp: {self.method}'s parameter is "
                             f"fixed (set theta_branches: 0)")
        if self.workers > MAX_WORKERS:
            raise ValueError(f"workers = {self.workers} must be <= {MAX_WORKERS}")

    def sim_config(self, path: Path | None = None) -> SimConfig:
        base = load_sim_config(path)
        physics = dataclasses.replace(base.physics, grid_per_edge=self.sim.grid_per_edge,
                                      time_step_s=self.sim.time_step_s)
        gripper = dataclasses.replace(base.gripper, grasp_radius_m=self.sim.grasp_radius_m)
        return dataclasses.replace(base, physics=physics, gripper=gripper, with_arm=False)

    def primitives(self) -> PrimitiveConfig:
        return load_primitives_config().primitives

    def min_place_distance_px(self, sim_config_path: Path | None = None) -> int:
        """The learner's pick-to-place minimum in the policy image [px] (the dynamic primitive's distance)."""
        from qdp_policy.core.policy import min_place_distance_px

        sim, prims = self.sim_config(sim_config_path), self.primitives()  # each reads its YAML
        camera = sim.camera.policy_camera()
        camera = camera.with_intrinsics(camera.intrinsics.centre_square(self.net.image_side_px))
        return min_place_distance_px(camera, self.action.spec(prims), prims.min_dynamic_distance_m)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def load_train_config(path: Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """TrainConfig from `path` (default config/train.yaml); ConfigError names the file and field.

    `overrides` are `dotted.key=value` strings (`action.primitive=drag`, `net.architecture=f2f`), each value
    parsed as YAML and applied to the file's parameters before the strict load, so an override is checked
    exactly like the file (an unknown key or a wrong type is an error) and the checkpoint records the result.
    """
    path = path if path is not None else config_dir() / "train.yaml"
    return _train_config(load_train_params(path), f"{path} [{NODE_NAME}]", overrides)


BASE_KEY = "base"
"""Top-level key of an overlay file: the file (relative to the overlay's folder) whose parameters it starts from."""


def load_train_params(path: Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The nested `qdp_train` parameters of `path`; an overlay (a top-level `base: FILE`) names only what differs
    from FILE's, which are loaded first (recursively) and updated key by key, lists replaced whole."""
    path = Path(path).resolve()
    if path in _seen:
        raise ConfigError(f"{path}: '{BASE_KEY}' files form a loop: {' -> '.join(str(p) for p in (*_seen, path))}")
    params = load_ros_yaml(path, NODE_NAME)
    doc = yaml.safe_load(path.read_text())
    base = doc.get(BASE_KEY)
    if base is None:
        return params
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: '{BASE_KEY}' must name a YAML file (e.g. base: train.yaml), got {base!r}")
    merged = load_train_params(path.parent / base, (*_seen, path))
    _merge(merged, params)
    return merged


def _merge(into: dict, update: dict) -> None:
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def recorded_train_config(checkpoint: Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The TrainConfig a training checkpoint records (what `qdp_train --resume` continues with), with
    `overrides` applied on top as in `load_train_config`. CheckpointError when the checkpoint is missing,
    corrupt or records no config; ConfigError when the record or an override does not fit TrainConfig."""
    import copy

    from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint

    payload = load_checkpoint(Path(checkpoint))
    recorded = payload.get("train_config")
    if not isinstance(recorded, dict) or not recorded:
        raise CheckpointError(f"{checkpoint} records no training config; pass --config and the --set options it "
                              f"was trained with")
    return _train_config(copy.deepcopy(recorded), f"{checkpoint} [train_config]", overrides)


def _train_config(params: dict, where: str, overrides: list[str] | tuple[str, ...]) -> TrainConfig:
    """The TrainConfig of `params` with `overrides` applied. `net.num_theta`, the theta-net's outputs, derives from
    the action (one per value of its parameter): where the parameters leave it out it is set to that count, and a
    configured value that differs from it is an error naming both."""
    for item in overrides:
        _apply_override(params, item)
    try:
        cfg = dataclass_from_dict(TrainConfig, params, where=where)
        try:  # the primitive/parameter pair is only checked against the primitives config here
            spec = cfg.action.spec(cfg.primitives())
        except ConfigError:
            raise
        except ValueError as exc:
            raise ConfigError(f"{where}.action: {exc}") from exc
        configured = (params.get("net") or {}).get("num_theta")
        if configured is not None and cfg.net.num_theta != spec.num_values:
            raise ConfigError(f"{where}.net: num_theta = {cfg.net.num_theta} disagrees with the action "
                              f"({spec.primitive} learning {spec.parameter}: {spec.num_values} values "
                              f"{list(spec.values)}); leave net.num_theta out, it is derived from the action, or "
                              f"set it to {spec.num_values}")
    except ConfigError as exc:
        if not overrides:
            raise
        raise ConfigError(f"{exc} (after the overrides {list(overrides)})") from exc
    return dataclasses.replace(cfg, net=dataclasses.replace(cfg.net, num_theta=spec.num_values))


def add_override_argument(parser) -> None:
    """The `--set KEY=VALUE` option of the training, offline-training and evaluation commands."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a training-config value, e.g. --set action.primitive=drag --set "
                             "action.parameter=duration_s (repeatable; checked like the file, recorded in the "
                             "checkpoint)")


def _apply_override(params: dict, item: str) -> None:
    """Set `a.b.c=value` in the nested parameter dict (the section must exist; the leaf may be new, and the
    strict load then rejects it if TrainConfig has no such field)."""
    key, sep, raw = item.partition("=")
    parts = key.strip().split(".")
    if not sep or not all(parts):
        raise ConfigError(f"override {item!r} must look like section.key=value (e.g. action.primitive=drag)")
    node = params
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if not isinstance(child, dict):
            raise ConfigError(f"override {item!r}: {'.'.join(parts[:i + 1])} is not a section of the training "
                              f"config; sections: {sorted(k for k, v in node.items() if isinstance(v, dict))}")
        node = child
    try:
        node[parts[-1]] = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {item!r}: the value is not valid YAML ({exc})") from exc
