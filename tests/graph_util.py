"""Helpers of the graph tests and benches: node processes on a private ROS domain, and a goal client that talks to
them (bench/graph.py and bench/robustness.py add tests/ to their path for it)."""

from __future__ import annotations

import os
import random
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qdp_bringup.core.launch import NodeSpec
from qdp_common.dds import ensure_localhost_dds
from qdp_common.paths import config_dir

WAIT_S = 60.0


def graph_env() -> dict[str, str]:
    """Environment of the node processes: localhost DDS on a domain of their own (no crosstalk with other runs)."""
    env = dict(os.environ)
    ensure_localhost_dds(env)
    env["ROS_DOMAIN_ID"] = os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(20, 99)))
    env["PYTHONUNBUFFERED"] = "1"
    return env


def spec(name: str, package: str, yaml_files: list[str], params: list[str] = ()) -> NodeSpec:
    cfg = config_dir()
    return NodeSpec(name, package, name, tuple(cfg / f for f in yaml_files), tuple(params))


def proc_stat(pid: int) -> list[str] | None:
    """The fields of /proc/PID/stat after "pid (comm)": [state, ppid, ...]; None once the process is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def descendants(pid: int) -> list[int]:
    """The pids of every process below `pid` (children in sessions of their own included), from /proc."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := proc_stat(int(entry.name))) is not None:
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = [], list(children.get(pid, []))
    while todo:
        child = todo.pop()
        found.append(child)
        todo.extend(children.get(child, []))
    return found


def stop_popen(popen: subprocess.Popen, sig: int = 2, timeout_s: float = 15.0) -> int:
    """Send `sig` (default SIGINT) to a running process; after `timeout_s` SIGKILL it and every process below it
    (a `ros2 run` that did not stop leaves no qdp_bringup or nodes running on); its exit code."""
    if popen.poll() is None:
        popen.send_signal(sig)
        try:
            popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            below = descendants(popen.pid)  # before the kill: then they would belong to init
            popen.kill()
            for pid in below:
                try:
                    os.kill(pid, 9)
                except ProcessLookupError:
                    pass
            popen.wait(timeout=timeout_s)
    return popen.returncode


def arm_container(tmp: Path, env: dict[str, str], sim_params: tuple[str, ...] = (),
                  primitives_params: tuple[str, ...] = ()) -> Proc:
    """arm_container (sim_node and primitives_node, lockstep in memory) with the shipped files and the bring-up
    profile, the overrides going to one node each."""
    from qdp_bringup.core.launch import arm_container_spec

    cfg = config_dir()
    files = (cfg / "sim.yaml", cfg / "primitives.yaml", cfg / "bringup.yaml")
    return Proc(arm_container_spec(files, sim_params, primitives_params), tmp, env)


class Proc:
    """A node process with its output in a log file."""

    def __init__(self, node: NodeSpec, log_dir: Path, env: dict[str, str]) -> None:
        self.spec = node
        self.log = log_dir / f"{node.name}.log"
        self._fh = self.log.open("w")
        self.popen = subprocess.Popen(node.command(), stdout=self._fh, stderr=subprocess.STDOUT, env=env)
        self.stopped = False

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig: int = 2, timeout_s: float = 15.0) -> int | None:
        self.stopped = True
        stop_popen(self.popen, sig, timeout_s)
        self._fh.close()
        return self.popen.returncode

    def output(self) -> str:
        return self.log.read_text()


def raise_if_dead(*procs: Proc) -> None:
    """AssertionError with the log's end of the first of `procs` that has died (a stopped one is not checked)."""
    for proc in procs:
        if not proc.stopped and not proc.alive():
            raise AssertionError(f"{proc.spec.name} died:\n{proc.output()[-3000:]}")


def wait_for(spin: Callable[[], None], cond: Callable[[], Any], timeout_s: float = WAIT_S, what: str = "") -> Any:
    """Spin until cond() is truthy (returned) or fail after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        spin()
        value = cond()
        if value:
            return value
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


FINAL = (1, 3, 4)
"""PrimitiveStatus states that end a goal: REJECTED, SUCCEEDED, FAILED."""


class GoalClient:
    """A client node of the graph in this process (its own context, localhost DDS) that sends goals on
    `primitive_goal` as policy_node does (qdp_primitives.ros.convert.goal_msg) and keeps every `primitive_status`
    and `episode` it receives. `alive()`, called at every spin, raises where a process it talks to has died.
    Close it, or use it as a context manager."""

    def __init__(self, name: str, alive: Callable[[], None] | None = None, goal_qos: Any = None,
                 status_qos: Any = None) -> None:
        from qdp_common.ros import qos
        from qdp_common.ros.client import private_node
        from qdp_interfaces.msg import EpisodeState, PrimitiveGoal, PrimitiveStatus

        self._context = private_node(name)
        self.node, self.executor = self._context.__enter__()
        self.alive = alive
        self.statuses: list[Any] = []
        self.episodes: list[Any] = []
        self.node.create_subscription(PrimitiveStatus, "primitive_status", self.statuses.append,
                                      qos.STATUS if status_qos is None else status_qos)
        self.node.create_subscription(EpisodeState, "episode", self.episodes.append, qos.LATCHED)
        self.pub = self.node.create_publisher(PrimitiveGoal, "primitive_goal",
                                              qos.GOALS if goal_qos is None else goal_qos)

    def spin(self, timeout_s: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
        if self.alive is not None:
            self.alive()

    def wait(self, cond: Callable[[], Any], what: str, timeout_s: float = WAIT_S) -> Any:
        return wait_for(self.spin, cond, timeout_s, what)

    def send(self, goal: Any, goal_id: str, readers: int = 1) -> None:
        """Publish `goal` (qdp_primitives.core.primitives.PrimitiveGoal) as `goal_id` once `readers` subscribers of
        the goal topic are matched (primitives_node, and the recorder where one runs)."""
        from qdp_primitives.ros.convert import goal_msg

        self.wait(lambda: self.pub.get_subscription_count() >= readers, f"{readers} reader(s) of primitive_goal")
        self.pub.publish(goal_msg(goal, goal_id, 0))

    def status(self, goal_id: str, states: tuple[int, ...] = FINAL) -> Any:
        """The newest status of `goal_id` in one of `states` (default: final), or None."""
        return next((s for s in reversed(self.statuses) if s.goal_id == goal_id and s.state in states), None)

    def result(self, goal_id: str, timeout_s: float = WAIT_S) -> Any:
        """`goal_id`'s final status, waiting up to `timeout_s` for it."""
        return self.wait(lambda: self.status(goal_id), f"goal {goal_id}'s final status", timeout_s)

    def close(self) -> None:
        self._context.__exit__(None, None, None)

    def __enter__(self) -> GoalClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
