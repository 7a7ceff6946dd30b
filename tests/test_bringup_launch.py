"""qdp_bringup's command line: which processes it starts with which parameters (no process is started), and the
bring-up profile's sim config."""

from __future__ import annotations

from pathlib import Path

import pytest

from qdp_bringup.core import launch

REPO = Path(__file__).resolve().parents[1]


def _specs(argv: list[str]) -> dict[str, launch.NodeSpec]:
    return {s.name: s for s in launch.graph_specs(launch.parse_args(argv))}


def test_sim_params_reach_sim_node_in_the_container_after_the_seed() -> None:
    specs = _specs(["--seed", "4", "--sim-param", "physics.grid_per_edge:=12",
                    "--sim-param", "gripper.grasp_radius_m:=0.03"])
    container = specs["arm_container"]
    assert container.options == ("--sim-param=seed:=4", "--sim-param=physics.grid_per_edge:=12",
                                 "--sim-param=gripper.grasp_radius_m:=0.03")
    assert container.params == ()  # a plain -p would reach primitives_node too, which rejects it
    assert "sim_node" not in specs and "primitives_node" not in specs


def test_sim_params_reach_sim_node_alone_with_separate_arm() -> None:
    specs = _specs(["--separate-arm", "--sim-param", "physics.grid_per_edge:=12"])
    assert specs["sim_node"].params == ("seed:=0", "physics.grid_per_edge:=12")
    assert specs["primitives_node"].params == ()


def test_policy_params_reach_policy_node_after_the_interactions_and_checkpoint() -> None:
    specs = _specs(["--interactions", "3", "--checkpoint", "m.pt", "--policy-param", "stop_on_value:=false",
                    "--policy-param", "target_coverage:=0.9"])
    assert specs["policy_node"].params == ("max_interactions:=3", "checkpoint:=m.pt", "stop_on_value:=false",
                                           "target_coverage:=0.9")
    assert specs["arm_container"].options == ("--sim-param=seed:=0",)


def test_camera_coverage_adds_coverage_node_and_points_the_statuses_at_it_in_every_arrangement() -> None:
    topic = "node.coverage_topic:=perception/coverage"
    assert "coverage_node" not in _specs([]) and "coverage_node" not in _specs(["--coverage", "sim"])
    inside = _specs(["--coverage", "camera"])
    assert inside["coverage_node"].package == "qdp_perception" and inside["coverage_node"].params == ()
    assert f"--primitives-param={topic}" in inside["arm_container"].options
    assert _specs(["--coverage", "camera", "--separate-arm"])["primitives_node"].params == (topic,)
    assert _specs(["--coverage", "camera", "--controller", "external"])["primitives_node"].params == (
        "controller:=external", topic)


def test_an_unknown_coverage_source_is_a_usage_error_naming_both(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        launch.parse_args(["--coverage", "mesh"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("qdp_bringup: error: --coverage: ") and "sim, camera" in err, err


@pytest.mark.parametrize("bad", ["physics.grid_per_edge=12", ":=12", "a b:=1"])
def test_a_malformed_sim_param_is_a_usage_error_naming_it(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        launch.parse_args(["--sim-param", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("qdp_bringup: error: --sim-param: ") and err.count("\n") == 1
    assert (bad if " " not in bad else repr(bad)) in err and "KEY:=VALUE" in err


def test_the_bringup_profile_steps_the_sim_once_per_control_period() -> None:
    """The lockstep steps the physics once per torque command, so the profile's sim time step must be
    primitives_node's control period; the merged sim config also passes the cloth's stability check."""
    import yaml

    from qdp_franka_sim.core.load import load_profiled_sim_config

    cfg = load_profiled_sim_config()  # config/sim.yaml + config/bringup.yaml, checked like sim_node's YAML
    profile = yaml.safe_load((REPO / "config" / "bringup.yaml").read_text())
    control_period_s = profile["primitives_node"]["ros__parameters"]["node"]["control_period_s"]
    assert profile["sim_node"]["ros__parameters"]["node"]["lockstep"] is True
    assert cfg.with_arm and cfg.physics.time_step_s == control_period_s
