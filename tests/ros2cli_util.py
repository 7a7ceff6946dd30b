"""Helpers of the `ros2` command tests: run it (in the foreground or as a background process stopped with
Ctrl-C) on the test's private ROS domain, and wait for what it prints."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from graph_util import graph_env, stop_popen

ROS2 = str(Path(sys.prefix) / "bin" / "ros2")


PRESENT_DISCOVERY_S = "30"
"""How long a command waits for what a test expects to be there (found as soon as discovery sees it; a loaded
machine can take longer than the 5 s default). Tests of what is absent set a short value themselves."""


def cli_env() -> dict[str, str]:
    """graph_env() (localhost DDS, this test run's domain) for qdp's own `ros2`, the venv's bin first on PATH."""
    env = graph_env()
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    env["QDP_ROS2CLI"] = "1"
    env.setdefault("QDP_ROS2CLI_DISCOVERY_S", PRESENT_DISCOVERY_S)
    env["PATH"] = os.pathsep.join([str(Path(sys.prefix) / "bin"), env.get("PATH", "")])
    return env


def ros2(*args: str, timeout_s: float = 60.0, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([ROS2, *args], capture_output=True, text=True, env=env or cli_env(), timeout=timeout_s)


class Background:
    """A `ros2 ...` (or any) command running on its own; its output goes to a file."""

    def __init__(self, args: list[str], log: Path, env: dict[str, str] | None = None,
                 program: str | None = ROS2) -> None:
        """Runs `program args...` (program None: `args` is the whole command line)."""
        self.log = log
        self._fh = log.open("w")
        cmd = [program, *args] if program else args
        self.popen = subprocess.Popen(cmd, stdout=self._fh, stderr=subprocess.STDOUT, env=env or cli_env())

    def output(self) -> str:
        return self.log.read_text()

    def wait_for(self, cond: Callable[[str], bool], timeout_s: float = 60.0, what: str = "") -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            text = self.output()
            if cond(text):
                return text
            if self.popen.poll() is not None:
                text = self.output()
                if cond(text):
                    return text
                raise AssertionError(f"{self.popen.args} exited with {self.popen.returncode} before {what}:\n{text}")
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}:\n{self.output()[-3000:]}")

    def stop(self, timeout_s: float = 30.0) -> int:
        """Ctrl-C, then the exit code (SIGKILL after `timeout_s`)."""
        code = stop_popen(self.popen, signal.SIGINT, timeout_s)
        self._fh.close()
        return code
