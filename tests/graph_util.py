"""Helpers of the graph tests and benches: node processes on a private ROS domain (bench/graph.py and
bench/robustness.py add tests/ to their path for it). The goal client that talks to them is the product's,
qdp_primitives.ros.goal_client.GoalClient."""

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


def graph_env(domains: tuple[int, int] = (20, 99)) -> dict[str, str]:
    """Environment of the node processes: localhost DDS on a domain of their own (no crosstalk with other runs), drawn
    from `domains` (inclusive; the benches draw from ranges of their own) once per process."""
    env = dict(os.environ)
    ensure_localhost_dds(env)
    env["ROS_DOMAIN_ID"] = os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(*domains)))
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
"""PrimitiveStatus states that end a goal: REJECTED, SUCCEEDED, FAILED (qdp_primitives.ros.convert.FINAL_STATES)."""
