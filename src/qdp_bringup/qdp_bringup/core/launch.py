"""qdp_bringup: start the whole graph as separate processes with their YAML, show their logs, stop them all.

There is no `ros2 launch` here, so this is a small process supervisor: every node runs its installed
executable (`<prefix>/lib/<package>/<executable>`, what `ros2 run` runs) with
`--ros-args --params-file config/<node>.yaml [--params-file config/bringup.yaml] [-p ...]`, its output is
printed line by line prefixed with the node's name, and
- sim_node and primitives_node share one process, `arm_container` (their 1 kHz lockstep in memory), unless
  `--separate-arm` runs them as two with the lockstep over DDS;
- Ctrl-C or SIGTERM stops every node (SIGINT, then SIGTERM, then SIGKILL after a grace period each);
- the node marked `ends_episode` (the policy) exiting with 0 ends the run: the others are stopped cleanly;
- any node exiting otherwise stops the run with its exit code and its last output lines, not a hang;
- `--timeout-s` bounds the whole run.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from qdp_common.dds import ensure_localhost_dds
from qdp_common.paths import config_dir

GRACE_S = 5.0
"""Time a node gets to stop after each of SIGINT and SIGTERM before the next signal [s]."""
POLL_S = 0.1


@dataclass(frozen=True)
class NodeSpec:
    """One process of the graph."""

    name: str
    package: str
    executable: str
    params_files: tuple[Path, ...] = ()
    params: tuple[str, ...] = ()
    """`key:=value` overrides."""
    ends_episode: bool = False
    """Its clean exit (0) means the run is over."""
    options: tuple[str, ...] = ()
    """Arguments before `--ros-args` (the executable's own options)."""
    rename: bool = True
    """Name the node `name` (`-r __node:=name`); False for a container of several nodes."""

    def command(self) -> list[str]:
        """The command line: the installed executable with its ROS arguments."""
        exe = Path(sys.prefix) / "lib" / self.package / self.executable
        if not exe.is_file():
            raise FileNotFoundError(f"{exe} not found: run scripts/setup.sh (colcon installs the nodes there)")
        ros = [*self.options, "--ros-args"] + (["-r", f"__node:={self.name}"] if self.rename else [])
        for path in self.params_files:
            ros += ["--params-file", str(path)]
        for p in self.params:
            ros += ["-p", p]
        return [str(exe), *ros]


@dataclass
class _Running:
    spec: NodeSpec
    proc: subprocess.Popen
    tail: deque = field(default_factory=lambda: deque(maxlen=20))
    reader: threading.Thread | None = None


class Supervisor:
    """Runs NodeSpecs as processes until the episode ends, one fails, a signal comes or time runs out."""

    def __init__(self, specs: Sequence[NodeSpec], out=sys.stdout) -> None:  # noqa: ANN001 - a text stream
        self.specs = list(specs)
        self.out = out
        self.running: list[_Running] = []
        self._lock = threading.Lock()
        self._stop_requested: str | None = None

    def _print(self, line: str) -> None:
        with self._lock:
            print(line, file=self.out, flush=True)

    def _start(self, spec: NodeSpec, env: dict[str, str]) -> _Running:
        proc = subprocess.Popen(spec.command(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
                                env=env, start_new_session=True)  # own group: a Ctrl-C reaches us, we pass it on
        run = _Running(spec, proc)

        def pump() -> None:
            for line in proc.stdout:
                line = line.rstrip("\n")
                run.tail.append(line)
                self._print(f"[{spec.name}] {line}")

        run.reader = threading.Thread(target=pump, daemon=True)
        run.reader.start()
        return run

    def request_stop(self, why: str) -> None:
        """Ask the run to end (e.g. from a signal handler)."""
        self._stop_requested = why

    def run(self, timeout_s: float | None = None) -> int:
        """Start everything and supervise; returns 0 for a finished episode or a requested stop, else non-zero."""
        env = dict(os.environ)
        ensure_localhost_dds(env)
        env["PYTHONUNBUFFERED"] = "1"  # log lines appear as they are written
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        code = 0
        try:
            for spec in self.specs:
                self.running.append(self._start(spec, env))
                self._print(f"[qdp_bringup] started {spec.name} (pid {self.running[-1].proc.pid})")
            code = self._supervise(deadline)
        finally:
            self._stop_all()
        return code

    def _supervise(self, deadline: float | None) -> int:
        while True:
            if self._stop_requested:
                self._print(f"[qdp_bringup] stopping: {self._stop_requested}")
                return 0
            if deadline is not None and time.monotonic() > deadline:
                self._print("[qdp_bringup] ERROR: the run exceeded --timeout-s; stopping every node")
                return 124
            for run in self.running:
                rc = run.proc.poll()
                if rc is None:
                    continue
                if rc == 0 and run.spec.ends_episode:
                    self._print(f"[qdp_bringup] {run.spec.name} finished the episode; stopping the graph")
                    return 0
                run.reader.join(timeout=1.0)
                self._print(f"[qdp_bringup] ERROR: {run.spec.name} exited with code {rc}; stopping the graph. "
                            f"Its last output:")
                for line in run.tail:
                    self._print(f"[qdp_bringup]   | {line}")
                return rc or 1
            time.sleep(POLL_S)

    def _stop_all(self) -> None:
        alive = [r for r in self.running if r.proc.poll() is None]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for run in alive:
                if run.proc.poll() is None:
                    run.proc.send_signal(sig)
            end = time.monotonic() + GRACE_S
            while time.monotonic() < end and any(r.proc.poll() is None for r in alive):
                time.sleep(POLL_S)
            alive = [r for r in alive if r.proc.poll() is None]
            if not alive:
                break
            self._print(f"[qdp_bringup] {[r.spec.name for r in alive]} still running after {sig.name}")
        for run in self.running:
            if run.reader is not None:
                run.reader.join(timeout=1.0)


def arm_container_spec(params_files: tuple[Path, ...], sim_params: tuple[str, ...] = (),
                       primitives_params: tuple[str, ...] = ()) -> NodeSpec:
    """The process hosting sim_node and primitives_node with their lockstep in memory (qdp_bringup.ros.arm_container);
    its params files are keyed by node name, the overrides go to one node each."""
    options = [f"--sim-param={p}" for p in sim_params] + [f"--primitives-param={p}" for p in primitives_params]
    return NodeSpec("arm_container", "qdp_bringup", "arm_container", params_files, options=tuple(options),
                    rename=False)


def graph_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """The graph's processes for the command-line options."""
    cfg = config_dir()
    profile = (Path(args.profile),) if args.profile else ()
    sim_params = (f"seed:={args.seed}", *args.sim_param)
    if args.separate_arm:
        specs = [
            NodeSpec("sim_node", "qdp_franka_sim", "sim_node", (cfg / "sim.yaml", *profile), sim_params),
            NodeSpec("primitives_node", "qdp_primitives", "primitives_node", (cfg / "primitives.yaml", *profile)),
        ]
    else:
        specs = [arm_container_spec((cfg / "sim.yaml", cfg / "primitives.yaml", *profile), sim_params)]
    specs.append(NodeSpec("camera_node", "qdp_perception", "camera_node", (cfg / "camera.yaml", *profile)))
    if args.bag:
        specs.append(NodeSpec("recorder_node", "qdp_bringup", "recorder_node", (cfg / "recorder.yaml", *profile),
                              (f"bag_path:={args.bag}",)))
    if not args.no_policy:
        params = [f"max_interactions:={args.interactions}"] if args.interactions is not None else []
        if args.checkpoint:
            params.append(f"checkpoint:={args.checkpoint}")
        params += args.policy_param
        specs.append(NodeSpec("policy_node", "qdp_policy", "policy_node", (cfg / "policy.yaml", *profile),
                              tuple(params), ends_episode=True))
    return specs


def _param(text: str) -> str:
    """argparse type of `--sim-param` and `--policy-param`: `key:=value` with a non-empty key (the value is the
    node's to check)."""
    key, sep, _value = text.partition(":=")
    if not sep or not key.strip() or " " in key:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY:=VALUE (e.g. physics.grid_per_edge:=12)")
    return text


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """qdp_bringup's options (a usage error exits with code 2, naming what was wrong)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="episode seed (sim_node's `seed`)")
    parser.add_argument("--bag", default="", help="record into this new bag directory (default: no recording)")
    parser.add_argument("--profile", default=str(config_dir() / "bringup.yaml"),
                        help="extra params file applied to every node after its own "
                             "(default config/bringup.yaml; '' none)")
    parser.add_argument("--sim-param", action="append", default=[], metavar="KEY:=VALUE", type=_param,
                        help="override one of sim_node's parameters after the profile, e.g. "
                             "physics.grid_per_edge:=12 (repeatable; checked by sim_node like its YAML)")
    parser.add_argument("--policy-param", action="append", default=[], metavar="KEY:=VALUE", type=_param,
                        help="override one of policy_node's parameters, e.g. stop_on_value:=false (repeatable; "
                             "checked by policy_node like its YAML)")
    parser.add_argument("--no-policy", action="store_true", help="no policy_node: goals come from elsewhere")
    parser.add_argument("--separate-arm", action="store_true",
                        help="sim_node and primitives_node as two processes, the 1 kHz lockstep over DDS (default: "
                             "both in arm_container, the lockstep in memory; about twice as fast)")
    parser.add_argument("--interactions", type=int, default=None, help="override policy_node's max_interactions")
    parser.add_argument("--checkpoint", default="", help="override policy_node's checkpoint")
    parser.add_argument("--timeout-s", type=float, default=None, help="stop everything after this long (exit 124)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """`qdp_bringup`: the whole graph until the policy ends the episode (or Ctrl-C)."""
    args = parse_args(argv)
    supervisor = Supervisor(graph_specs(args))
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, _f: supervisor.request_stop(f"{signal.Signals(s).name} received"))
    return supervisor.run(args.timeout_s)


if __name__ == "__main__":
    sys.exit(main())
