"""policy_node in the graph: it drives goals by itself, and a restarted policy_node resumes the episode
(waits for its goal in flight, counts it, goes on with the next number, stops at max_interactions); the value
stop rule ends an episode without sending the move and says why on policy/episode_end; a checkpoint the rule
cannot read is refused by name."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

from graph_util import Proc, graph_env, spec, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TIMEOUT_S = 600.0


@pytest.fixture
def graph(tmp_path: Path) -> Iterator[dict]:
    import os

    from qdp_common.ros import qos
    from qdp_common.ros.client import private_node
    from qdp_interfaces.msg import PolicyEpisodeEnd, PrimitiveStatus
    from qdp_policy.core.inference import write_untrained_checkpoint

    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    checkpoint = write_untrained_checkpoint(tmp_path / "untrained.pt", "dynamic", seed=1)
    procs = [Proc(spec("sim_node", "qdp_franka_sim", ["sim.yaml", "bringup.yaml"],
                       ["physics.grid_per_edge:=8", "seed:=5"]),
                  tmp_path, env),
             Proc(spec("primitives_node", "qdp_primitives", ["primitives.yaml", "bringup.yaml"]), tmp_path, env),
             Proc(spec("camera_node", "qdp_perception", ["camera.yaml"], ["image_scale:=0.25", "rate_hz:=5.0"]),
                  tmp_path, env)]
    statuses: list[PrimitiveStatus] = []
    ends: list = []
    policy_spec = spec("policy_node", "qdp_policy", ["policy.yaml"],
                       [f"checkpoint:={checkpoint}", "max_interactions:=2", "history_wait_s:=1.0",
                        "stop_on_value:=false"])
    try:
        with private_node("policy_test_client") as (node, executor):
            node.create_subscription(PrimitiveStatus, "primitive_status", statuses.append, qos.EVENTS)
            node.create_subscription(PolicyEpisodeEnd, "policy/episode_end", ends.append, qos.LATCHED)
            yield {"tmp": tmp_path, "env": env, "procs": procs, "statuses": statuses, "policy_spec": policy_spec,
                   "ends": ends,
                   "spin": lambda: executor.spin_once(timeout_sec=0.05)}
    finally:
        for proc in procs:
            proc.stop()


def _ids(statuses: list, state: int) -> list[str]:
    return [s.goal_id for s in statuses if s.state == state]


def test_restarted_policy_node_resumes_the_episode(graph: dict) -> None:
    from qdp_interfaces.msg import PrimitiveStatus as S

    first_log = graph["tmp"] / "first"
    first_log.mkdir()
    first = Proc(graph["policy_spec"], first_log, graph["env"])
    try:
        running = wait_for(graph["spin"], lambda: _ids(graph["statuses"], S.RUNNING), TIMEOUT_S,
                           "the policy's first goal")
    finally:
        first.stop(signal.SIGKILL)  # killed mid-primitive
    goal0 = running[0]
    assert goal0.endswith("/000")
    episode = goal0.rsplit("/", 1)[0]
    second = Proc(graph["policy_spec"], graph["tmp"], graph["env"])
    try:
        wait_for(graph["spin"], lambda: not second.alive(), TIMEOUT_S, "the restarted policy to finish the episode")
    finally:
        code = second.stop()
    log = second.output()
    assert code == 0, log[-3000:]
    accepted = _ids(graph["statuses"], S.ACCEPTED)
    assert accepted == [f"{episode}/000", f"{episode}/001"], f"goals sent: {accepted}"
    assert f"episode {episode}: resuming after 1 interactions, next goal {episode}/001" in log
    assert f"episode {episode} done after 2 interactions: all 2 interactions made" in log
    end = wait_for(graph["spin"], lambda: graph["ends"], 30.0, "policy/episode_end")[-1]
    assert (end.episode_id, end.reason, end.interactions) == (episode, "max_interactions", 2)
    # the decisions were made with the arm filtered out of the image, from the sim's joint_states
    assert "decided in" in log and "; Q3 " in log and "arm not filtered out" not in log, log[-3000:]


def test_the_value_rule_ends_the_episode_without_sending_the_move(graph: dict) -> None:
    """The shipped policy (coverage-change reward) with a threshold above any value it gives: the first decided
    move is not sent, the episode ends with the reason on policy/episode_end, and the node exits 0."""
    from qdp_common.paths import repo_root

    shipped = repo_root() / "models" / "qdp_policy.pt"
    node = spec("policy_node", "qdp_policy", ["policy.yaml"],
                [f"checkpoint:={shipped}", "history_wait_s:=1.0", "stop_q_threshold:=99.0"])
    proc = Proc(node, graph["tmp"], graph["env"])
    try:
        wait_for(graph["spin"], lambda: not proc.alive(), TIMEOUT_S, "policy_node to end the episode")
    finally:
        code = proc.stop()
    log = proc.output()
    assert code == 0, log[-3000:]
    end = wait_for(graph["spin"], lambda: graph["ends"], 30.0, "policy/episode_end")[-1]
    assert end.reason == "no_gain_expected" and end.interactions == 0, end
    assert end.q_greedy < 99.0 and end.q_threshold == 99.0
    assert not graph["statuses"], "a goal was sent"
    assert "/000 not sent: no move is expected to help (the greedy move's Q3" in log, log[-3000:]
    assert "done after 0 interactions: no move is expected to help" in log


def test_a_checkpoint_the_value_rule_cannot_read_is_refused_by_name(tmp_path: Path) -> None:
    """An untrained checkpoint records no coverage-change reward: with the value rule on, policy_node refuses it,
    naming the file and the way out."""
    from qdp_policy.core.inference import write_untrained_checkpoint

    checkpoint = write_untrained_checkpoint(tmp_path / "untrained.pt")
    proc = Proc(spec("policy_node", "qdp_policy", ["policy.yaml"], [f"checkpoint:={checkpoint}"]), tmp_path,
                graph_env())
    try:
        proc.popen.wait(timeout=120)
    finally:
        code = proc.stop()
    log = proc.output()
    assert code not in (0, None), log[-2000:]
    assert str(checkpoint) in log and "stop_on_value:=false" in log, log[-2000:]
