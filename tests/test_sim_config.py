"""qdp_franka_sim.core.config: validation messages, seeded sampling, size presets, nested dict loading."""

from __future__ import annotations

import colorsys
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from qdp_common.config import ConfigError, dataclass_from_dict, load_config
from qdp_franka_sim.core.config import (
    SIZE_PRESETS,
    ClothParams,
    ClothRanges,
    CrumpleConfig,
    GripperConfig,
    PhysicsConfig,
    SimConfig,
)
from qdp_franka_sim.core.load import load_sim_config

REPO = Path(__file__).resolve().parents[1]


# --- validation: each error names the field, the value and what is allowed ---------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": (-0.1, 0.3)}, r"cloth.mass_kg = \(-0.1, 0.3\) must satisfy 0.01 <= low <= high <= 2.0"),
        ({"mass_kg": (0.3, 0.1)}, r"cloth.mass_kg = \(0.3, 0.1\) must satisfy 0.01 <= low <= high"),
        ({"mass_kg": (0.1, math.nan)}, r"cloth.mass_kg = \(0.1, nan\) must be a finite \(low, high\) pair"),
        ({"width_m": (0.05, 0.5), "length_m": (0.4, 0.5)},
         r"cloth.width_m = \(0.05, 0.5\) must satisfy 0.1 <= low <= high <= 1.0"),
        ({"width_m": (0.4, 0.5), "length_m": (0.4, 1.5)},
         r"cloth.length_m = \(0.4, 1.5\) must satisfy 0.1 <= low <= high <= 1.0"),
        ({"size_preset": "huge"}, r"cloth.size_preset = 'huge' is unknown; allowed: \['chequered_rag', "),
        ({"width_m": (0.4, 0.5)}, "cloth.width_m and cloth.length_m must be given together"),
        ({"length_m": (0.4, 0.5)}, "cloth.width_m and cloth.length_m must be given together"),
        ({"stretch_stiffness": (20.0, 2000.0)},
         r"cloth.stretch_stiffness = \(20.0, 2000.0\) must satisfy 1.0 <= low <= high <= 1000.0"),
        ({"bend_stiffness": (-1.0, 2.0)}, r"cloth.bend_stiffness = \(-1.0, 2.0\) must satisfy 0.0 <= low"),
        ({"damping": (0.0, 1.5)}, r"cloth.damping = \(0.0, 1.5\) must satisfy 0.0 <= low <= high <= 1.0"),
        ({"friction": (0.5, 3.0)}, r"cloth.friction = \(0.5, 3.0\) must satisfy 0.0 <= low <= high <= 2.0"),
    ],
)
def test_cloth_ranges_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ClothRanges(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": -0.2}, "cloth mass_kg = -0.2 must be positive"),
        ({"mass_kg": 0.0}, "cloth mass_kg = 0.0 must be positive"),
        ({"width_m": 1.2}, r"cloth width_m = 1.2 must be within \(0.1, 1.0\) m"),
        ({"length_m": 0.05}, r"cloth length_m = 0.05 must be within \(0.1, 1.0\) m"),
        ({"stretch_stiffness": -5.0}, "cloth stretch_stiffness = -5.0 must be finite and non-negative"),
        ({"damping": math.inf}, "cloth damping = inf must be finite and non-negative"),
        ({"friction": math.nan}, "cloth friction = nan must be finite"),
    ],
)
def test_cloth_params_validation(kwargs: dict, match: str) -> None:
    base = {"width_m": 0.5, "length_m": 0.5, "mass_kg": 0.2, "stretch_stiffness": 30.0, "bend_stiffness": 5.0,
            "damping": 0.03, "friction": 0.8}
    with pytest.raises(ValueError, match=match):
        ClothParams(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"grid_per_edge": 3}, r"physics.grid_per_edge = 3 must be within \[4, 64\]"),
        ({"grid_per_edge": 65}, r"physics.grid_per_edge = 65 must be within \[4, 64\]"),
        ({"time_step_s": 0.02}, r"physics.time_step_s = 0.02 must be within \[0.0001, 0.01\]"),
        ({"time_step_s": 0.0}, r"physics.time_step_s = 0.0 must be within \[0.0001, 0.01\]"),
        ({"collision_margin_m": 0.05}, r"physics.collision_margin_m = 0.05 must be within \[0.0005, 0.02\]"),
        ({"stability_limit": 5.0}, r"physics.stability_limit = 5.0 must be within \[0.1, 4.0\]"),
        ({"guard_max_abs_m": 0.1}, r"physics.guard_max_abs_m = 0.1 must be within \[0.5, 100.0\]"),
        ({"guard_max_step_s": 0.0}, r"physics.guard_max_step_s = 0.0 must be within \[0.001, 60.0\]"),
        ({"guard_every_n_steps": 0}, r"physics.guard_every_n_steps = 0 must be within \[1, 1000\]"),
        ({"time_step_s": math.nan}, r"physics.time_step_s = nan must be within"),
    ],
)
def test_physics_config_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PhysicsConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"repetitions": (2, 1)}, r"crumple.repetitions = \(2, 1\) must satisfy 1 <= low <= high <= 10"),
        ({"repetitions": (0, 1)}, r"crumple.repetitions = \(0, 1\) must satisfy 1 <= low"),
        ({"lift_factor": 0.5}, r"crumple.lift_factor = 0.5 must be within \[1.0, 3.0\]"),
        ({"lift_speed_mps": 0.0}, r"crumple.lift_speed_mps = 0.0 must be within \[0.05, 3.0\]"),
        ({"drop_offset_m": 0.5}, r"crumple.drop_offset_m = 0.5 must be within \[0.0, 0.3\]"),
        ({"settle_s": 0.0}, r"crumple.settle_s = 0.0 must be within \[0.1, 10.0\]"),
    ],
)
def test_crumple_config_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CrumpleConfig(**kwargs)


def test_gripper_and_seed_validation() -> None:
    with pytest.raises(ValueError, match=r"gripper.grasp_radius_m = 0.0 must be within \[0.001, 0.2\]"):
        GripperConfig(grasp_radius_m=0.0)
    with pytest.raises(ValueError, match=r"seed = -1 must be within \[0, 4294967295\]"):
        SimConfig(seed=-1)
    with pytest.raises(ValueError, match=r"seed = 4294967296 must be within \[0, 4294967295\]"):
        SimConfig(seed=2**32)


def test_defaults_are_valid_and_stable() -> None:
    cfg = SimConfig()
    assert cfg.physics.stability_number(cfg.cloth.stretch_stiffness[1], cfg.cloth.mass_kg[0]) <= 1.0


def test_stability_number_by_hand() -> None:
    # k dt^2 / m_node: 40 N/m * (0.002 s)^2 / (0.1 kg / 16^2) = 0.4096
    assert PhysicsConfig(grid_per_edge=16, time_step_s=0.002).stability_number(40.0, 0.1) == pytest.approx(0.4096)
    assert PhysicsConfig(grid_per_edge=32, time_step_s=0.001).stability_number(20.0, 0.2) == pytest.approx(0.1024)


@pytest.mark.parametrize(
    ("cloth", "physics"),
    [
        (ClothRanges(stretch_stiffness=(20.0, 1000.0)), PhysicsConfig()),  # stiff
        (ClothRanges(mass_kg=(0.01, 0.3)), PhysicsConfig()),  # light
        (ClothRanges(), PhysicsConfig(grid_per_edge=32)),  # fine grid: light nodes
        (ClothRanges(), PhysicsConfig(time_step_s=0.005)),  # long step
    ],
)
def test_unstable_combination_says_it_would_explode(cloth: ClothRanges, physics: PhysicsConfig) -> None:
    with pytest.raises(ValueError) as info:
        SimConfig(cloth=cloth, physics=physics)
    msg = str(info.value)
    assert "explode" in msg
    for name in ("cloth.stretch_stiffness", "cloth.mass_kg", "physics.time_step_s", "physics.stability_limit"):
        assert name in msg
    assert f"{physics.grid_per_edge}^2 grid" in msg
    worst = physics.stability_number(cloth.stretch_stiffness[1], cloth.mass_kg[0])
    assert f"{worst:.2f} > physics.stability_limit {physics.stability_limit}" in msg


def test_stability_limit_can_be_relaxed_explicitly() -> None:
    physics = PhysicsConfig(grid_per_edge=20, time_step_s=0.002, stability_limit=2.0)  # 1.49 <= 2.0
    with pytest.raises(ValueError, match="explode"):
        SimConfig(physics=PhysicsConfig(grid_per_edge=20, time_step_s=0.002))
    cfg = SimConfig(physics=physics)
    assert cfg.physics.grid_per_edge == 20


# --- sampling --------------------------------------------------------------------------------------------
def test_sampling_is_reproducible_by_seed() -> None:
    ranges = ClothRanges()
    a = [ranges.sample(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(7)
    first, second = ranges.sample(rng), ranges.sample(rng)
    assert first == a[0] and second != first  # the generator advances
    assert ranges.sample(np.random.default_rng(8)) != a[0]


def test_samples_stay_inside_the_ranges() -> None:
    ranges = ClothRanges()
    rng = np.random.default_rng(0)
    samples = [ranges.sample(rng) for _ in range(300)]
    width, length = SIZE_PRESETS["normal"]
    for name, (lo, hi) in [("width_m", width), ("length_m", length), ("mass_kg", ranges.mass_kg),
                           ("stretch_stiffness", ranges.stretch_stiffness), ("bend_stiffness", ranges.bend_stiffness),
                           ("damping", ranges.damping), ("friction", ranges.friction)]:
        values = np.array([getattr(s, name) for s in samples])
        assert values.min() >= lo and values.max() <= hi, name
        assert values.max() - values.min() > 0.8 * (hi - lo), f"{name} does not spread over its range"
    rgba = np.array([s.rgba for s in samples])
    assert rgba.min() >= 0.0 and rgba.max() <= 1.0 and np.all(rgba[:, 3] == 1.0)


def test_sampled_colour_matches_colorsys() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        h, s, v = rng.uniform(0, 1), rng.uniform(0, 1), rng.uniform(0, 1)
        ranges = ClothRanges(colour_hue=(h, h), colour_saturation=(s, s), colour_value=(v, v))
        rgba = ranges.sample(np.random.default_rng(1)).rgba
        np.testing.assert_allclose(rgba, (*colorsys.hsv_to_rgb(h, s, v), 1.0), atol=1e-12)


@pytest.mark.parametrize(("preset", "width_m", "length_m"),
                         [("towel", 0.3, 0.5), ("napkin", 0.5, 0.5), ("chequered_rag", 0.5, 0.7)])
def test_fixed_size_presets_sample_the_right_cloth(preset: str, width_m: float, length_m: float) -> None:
    cloth = ClothRanges(size_preset=preset).sample(np.random.default_rng(3))
    assert (cloth.width_m, cloth.length_m) == (width_m, length_m)
    assert cloth.flat_area_m2 == pytest.approx(width_m * length_m)


@pytest.mark.parametrize("preset", sorted(SIZE_PRESETS))
def test_every_preset_samples_inside_its_ranges(preset: str) -> None:
    (w_lo, w_hi), (l_lo, l_hi) = SIZE_PRESETS[preset]
    rng = np.random.default_rng(4)
    for _ in range(50):
        cloth = ClothRanges(size_preset=preset).sample(rng)
        assert w_lo <= cloth.width_m <= w_hi and l_lo <= cloth.length_m <= l_hi


def test_explicit_sizes_override_the_preset() -> None:
    ranges = ClothRanges(size_preset="towel", width_m=(0.2, 0.2), length_m=(0.8, 0.8))
    assert ranges.size_ranges_m == ((0.2, 0.2), (0.8, 0.8))
    cloth = ranges.sample(np.random.default_rng(0))
    assert (cloth.width_m, cloth.length_m) == (0.2, 0.8)


# --- nested dict -> SimConfig ------------------------------------------------------------------------
def test_dataclass_from_dict_builds_the_nested_config() -> None:
    data = {
        "seed": 5,
        "with_arm": True,
        "cloth": {"size_preset": "towel", "mass_kg": [0.2, 0.25], "width_m": [0.3, 0.4], "length_m": [0.5, 0.6]},
        "physics": {"grid_per_edge": 12, "time_step_s": 0.001},
        "crumple": {"repetitions": [2, 3]},
        "camera": {"policy_side_px": 64},
    }
    cfg = dataclass_from_dict(SimConfig, data, where="x")
    assert cfg.seed == 5 and cfg.with_arm is True
    assert cfg.cloth == ClothRanges(size_preset="towel", mass_kg=(0.2, 0.25), width_m=(0.3, 0.4), length_m=(0.5, 0.6))
    assert cfg.physics == PhysicsConfig(grid_per_edge=12, time_step_s=0.001)
    assert cfg.crumple.repetitions == (2, 3) and isinstance(cfg.crumple.repetitions, tuple)
    assert cfg.camera.policy_side_px == 64
    assert cfg.gripper == GripperConfig() and cfg.workspace == SimConfig().workspace


def test_dataclass_from_dict_rejects_an_unknown_nested_key() -> None:
    with pytest.raises(ConfigError, match=r"x\.physics: unknown key\(s\) \['grid'\] for PhysicsConfig"):
        dataclass_from_dict(SimConfig, {"physics": {"grid": 12}}, where="x")
    with pytest.raises(ConfigError, match=r"x: unknown key\(s\) \['arm'\] for SimConfig"):
        dataclass_from_dict(SimConfig, {"arm": True}, where="x")


def test_dataclass_from_dict_reports_range_errors_with_their_location() -> None:
    with pytest.raises(ConfigError, match=r"x\.cloth: cloth.mass_kg = \(-1.0, 0.3\) must satisfy"):
        dataclass_from_dict(SimConfig, {"cloth": {"mass_kg": [-1.0, 0.3]}}, where="x")
    with pytest.raises(ConfigError, match=r"x\.cloth\.mass_kg: expected 2 items"):
        dataclass_from_dict(SimConfig, {"cloth": {"mass_kg": [0.1, 0.2, 0.3]}}, where="x")
    with pytest.raises(ConfigError, match="explode"):  # the cross-field check of SimConfig itself
        dataclass_from_dict(SimConfig, {"physics": {"grid_per_edge": 32}}, where="x")


def test_sim_yaml_holds_the_defaults() -> None:
    # Training loads config/sim.yaml, tests build SimConfig(): the two must describe the same simulator.
    cfg = load_config(SimConfig, REPO / "config" / "sim.yaml", "sim_node")
    for f in dataclasses.fields(SimConfig):
        assert getattr(cfg, f.name) == getattr(SimConfig(), f.name), f.name


def test_a_profile_overrides_only_the_leaves_it_names(tmp_path: Path) -> None:
    """load_profiled_sim_config lays a profile over sim.yaml key by key, as a second --params-file does; the
    profile's node.* settings are sim_node's, not the simulator's."""
    from qdp_franka_sim.core.load import load_profiled_sim_config

    profile = tmp_path / "profile.yaml"
    profile.write_text("sim_node:\n  ros__parameters:\n    physics:\n      grid_per_edge: 10\n"
                       "    node:\n      lockstep: true\n")
    base = load_sim_config()
    cfg = load_profiled_sim_config(profile)
    assert cfg.physics == dataclasses.replace(base.physics, grid_per_edge=10)
    assert (cfg.cloth, cfg.gripper, cfg.with_arm) == (base.cloth, base.gripper, base.with_arm)
    profile.write_text("sim_node:\n  ros__parameters:\n    physics:\n      grid_per_edge: 3\n")
    with pytest.raises(ConfigError, match=r"profile\.yaml \[sim_node\].*grid_per_edge = 3 must be within \[4, 64\]"):
        load_profiled_sim_config(profile)
