"""qdp_bringup: start the whole graph as separate processes with their YAML, show their logs, stop them all.

There is no `ros2 launch` here, so this is a small process supervisor: every node runs its installed
executable (`<prefix>/lib/<package>/<executable>`, what `ros2 run` runs) with
`--ros-args --params-file config/<node>.yaml [--params-file config/bringup.yaml] [-p ...]`, its output is
printed line by line prefixed with the node's name, and
- sim_node and primitives_node share one process, `arm_container` (their 1 kHz lockstep in memory), unless
  `--separate-arm` runs them as two with the lockstep over DDS; with `--controller external` arm_container hosts
  sim_node and the stand-in of the robot's Cartesian controller instead, and primitives_node runs as a process of
  its own that streams pose targets to it (`controller: external`), as on a real cell;
- `--coverage camera` adds coverage_node (qdp_perception) and points primitives_node's `node.coverage_topic` at
  it, so the statuses carry the camera's coverage as on a real cell;
- Ctrl-C or SIGTERM stops every node (SIGINT, then SIGTERM, then SIGKILL after a grace period each);
- the node marked `ends_episode` (the policy) exiting with 0 ends the run: the others are stopped cleanly;
- any node exiting otherwise stops the run with its exit code and its last output lines, not a hang;
- `--timeout-s` bounds the whole run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
import typing
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from qdp_common import cli
from qdp_common.config import ConfigError, dataclass_from_dict, flatten, load_ros_yaml, nest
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

    def __init__(self, specs: Sequence[NodeSpec], out=sys.stdout) -> None:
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


COVERAGE_TOPIC = "perception/coverage"
"""coverage_node's topic, which primitives_node's statuses read with `--coverage camera`."""


def arm_container_spec(params_files: tuple[Path, ...], sim_params: tuple[str, ...] = (),
                       primitives_params: tuple[str, ...] = (), controller: str = "internal") -> NodeSpec:
    """The process hosting sim_node and primitives_node with their lockstep in memory (qdp_bringup.ros.arm_container),
    or with `controller="external"` sim_node and the stand-in of the robot's controller; its params files are keyed
    by node name, the overrides go to one node each."""
    options = [f"--sim-param={p}" for p in sim_params] + [f"--primitives-param={p}" for p in primitives_params]
    if controller != "internal":
        options.append(f"--controller={controller}")
    return NodeSpec("arm_container", "qdp_bringup", "arm_container", params_files, options=tuple(options),
                    rename=False)


def graph_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """The graph's processes for the command-line options."""
    cfg = config_dir()
    profile = (Path(args.profile),) if args.profile else ()
    sim_params = (f"seed:={args.seed}", *args.sim_param)
    prims_params = (f"node.coverage_topic:={COVERAGE_TOPIC}",) if args.coverage == "camera" else ()
    if _controller_mode(args) == "external":
        specs = [arm_container_spec((cfg / "sim.yaml", *profile), sim_params, controller="external"),
                 NodeSpec("primitives_node", "qdp_primitives", "primitives_node", (cfg / "primitives.yaml", *profile),
                          ("controller:=external", *prims_params))]
    elif args.separate_arm:
        specs = [
            NodeSpec("sim_node", "qdp_franka_sim", "sim_node", (cfg / "sim.yaml", *profile), sim_params),
            NodeSpec("primitives_node", "qdp_primitives", "primitives_node", (cfg / "primitives.yaml", *profile),
                     prims_params),
        ]
    else:
        specs = [arm_container_spec((cfg / "sim.yaml", cfg / "primitives.yaml", *profile), sim_params, prims_params)]
    specs.append(NodeSpec("camera_node", "qdp_perception", "camera_node", (cfg / "camera.yaml", *profile)))
    if args.coverage == "camera":
        specs.append(NodeSpec("coverage_node", "qdp_perception", "coverage_node", (cfg / "coverage.yaml", *profile)))
    if args.bag:
        specs.append(NodeSpec("recorder_node", "qdp_bringup", "recorder_node", (cfg / "recorder.yaml", *profile),
                              (f"bag_path:={args.bag}",)))
    if not args.no_policy:
        params = [f"max_interactions:={args.interactions}"] if args.interactions is not None else []
        if args.checkpoint is not None:
            params.append(f"checkpoint:={args.checkpoint}")
        params += args.policy_param
        specs.append(NodeSpec("policy_node", "qdp_policy", "policy_node", (cfg / "policy.yaml", *profile),
                              tuple(params), ends_episode=True))
    return specs


def _param(text: str) -> str:
    """argparse type of `--sim-param` and `--policy-param`: `key:=value` with a non-empty key (the key and the
    value are checked against the node's config by `check`)."""
    key, sep, _value = text.partition(":=")
    if not sep or not key.strip() or " " in key:
        raise argparse.ArgumentTypeError(cli.refusal(text, "KEY:=VALUE (e.g. physics.grid_per_edge:=12)"))
    return text


def _profile(text: str) -> str:
    """argparse type of `--profile`: '' (none) or a YAML file."""
    return text and str(cli.yaml_file(text))


SEED_MAX = 2**32 - 1
"""sim_node's seed range (SimConfig.seed)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """qdp_bringup's options (a usage error exits with code 2, one line naming the argument)."""
    parser = cli.ArgumentParser(prog="qdp_bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=cli.integer(0, SEED_MAX), default=0, help="episode seed (sim_node's `seed`)")
    parser.add_argument("--bag", type=cli.new_dir, default=None,
                        help="record into this new bag directory (default: no recording)")
    parser.add_argument("--profile", type=_profile, default=str(config_dir() / "bringup.yaml"),
                        help="extra params file applied to every node after its own "
                             "(default config/bringup.yaml; '' none)")
    parser.add_argument("--sim-param", action="append", default=[], metavar="KEY:=VALUE", type=_param,
                        help="override one of sim_node's parameters after the profile, e.g. "
                             "physics.grid_per_edge:=12 (repeatable; checked like sim_node's YAML before any "
                             "process starts)")
    parser.add_argument("--policy-param", action="append", default=[], metavar="KEY:=VALUE", type=_param,
                        help="override one of policy_node's parameters, e.g. stop_on_value:=false (repeatable; "
                             "checked like policy_node's YAML before any process starts)")
    parser.add_argument("--no-policy", action="store_true", help="no policy_node: goals come from elsewhere")
    parser.add_argument("--separate-arm", action="store_true",
                        help="sim_node and primitives_node as two processes, the 1 kHz lockstep over DDS (default: "
                             "both in arm_container, the lockstep in memory; about twice as fast)")
    parser.add_argument("--controller", type=_controller, default=None, metavar="internal|external",
                        help="who runs the impedance law: internal (primitives_node, torques at 1 kHz in lockstep "
                             "with the sim) or external (the robot's Cartesian controller, streamed pose targets; in "
                             "the sim its stand-in next to sim_node); default: the profile's primitives_node "
                             "controller, else internal")
    parser.add_argument("--coverage", type=cli.choice(("sim", "camera")), default="sim", metavar="sim|camera",
                        help="where primitives_node's statuses take the cloth's coverage from: sim (the sim's ground "
                             "truth, default) or camera (coverage_node's measurement on perception/coverage, as a "
                             "real cell has it)")
    parser.add_argument("--interactions", type=cli.positive_int, default=None,
                        help="override policy_node's max_interactions")
    parser.add_argument("--checkpoint", default=None,
                        help="override policy_node's checkpoint (an existing qdp checkpoint file)")
    parser.add_argument("--timeout-s", type=cli.positive_float, default=None,
                        help="stop everything after this long (exit 124)")
    return parser.parse_args(argv)


def _controller(text: str) -> str:
    """argparse type of `--controller`: internal or external."""
    if text not in ("internal", "external"):
        raise argparse.ArgumentTypeError(cli.refusal(text, "internal or external"))
    return text


def _controller_mode(args: argparse.Namespace) -> str:
    """`--controller`, else primitives_node's `controller` in config/primitives.yaml and the profile, else internal."""
    if args.controller is not None:
        return args.controller
    files = [config_dir() / "primitives.yaml", *([Path(args.profile)] if args.profile else [])]
    return str(_yaml_params(_NodeParams("primitives_node", ()), files).get("controller", "internal"))


def _leaves(cls: type, prefix: str = "") -> list[str]:
    """The dotted parameter names a node declares for dataclass `cls` (nested dataclasses as `a.b`)."""
    hints = typing.get_type_hints(cls)
    names = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        nested = isinstance(tp, type) and dataclasses.is_dataclass(tp)
        if f.init:
            names += _leaves(tp, f"{prefix}{f.name}.") if nested else [f"{prefix}{f.name}"]
    return names


@dataclass(frozen=True)
class _NodeParams:
    """A node whose parameters qdp_bringup checks before starting it: its YAML, its config dataclasses by prefix."""

    name: str
    configs: tuple[tuple[str, type], ...]
    """(parameter prefix, dataclass); the longest matching prefix claims a parameter."""

    def allowed(self) -> list[str]:
        return sorted(name for prefix, cls in self.configs for name in _leaves(cls, prefix))

    def build(self, flat: dict[str, Any], where: str) -> list[Any]:
        """The node's config objects from its flat parameters; ConfigError as the node would raise it."""
        unknown = sorted(set(flat) - set(self.allowed()))
        if unknown:
            raise ConfigError(f"{where}: unknown parameter(s) {unknown} of {self.name}")
        by_prefix = sorted(self.configs, key=lambda c: -len(c[0]))
        parts: dict[str, dict[str, Any]] = {prefix: {} for prefix, _cls in self.configs}
        for key, value in flat.items():
            prefix = next(p for p, _cls in by_prefix if key.startswith(p))
            parts[prefix][key[len(prefix):]] = value
        return [dataclass_from_dict(cls, nest(parts[prefix]), f"{where} {prefix or ''}".strip())
                for prefix, cls in self.configs]


def _sim_params() -> _NodeParams:
    with cli.quiet_native_stderr():  # the runner imports pybullet, which prints its build time on stderr
        from qdp_franka_sim.core.config import SimConfig  # deferred: pybullet, needed only to check sim params
        from qdp_franka_sim.core.runner import SimNodeConfig  # deferred, as above

    return _NodeParams("sim_node", (("", SimConfig), ("node.", SimNodeConfig)))


def _policy_params() -> _NodeParams:
    from qdp_policy.core.deploy import PolicyNodeConfig  # deferred: torch, needed only when the policy runs

    return _NodeParams("policy_node", (("", PolicyNodeConfig),))


def _yaml_params(node: _NodeParams, files: Sequence[Path]) -> dict[str, Any]:
    """The node's parameters from its params files, later ones over earlier ones (as ROS applies them); a file
    without a section for the node adds nothing."""
    flat: dict[str, Any] = {}
    for path in files:
        doc = yaml.safe_load(Path(path).read_text())
        if isinstance(doc, dict) and node.name in doc:
            flat.update(flatten(load_ros_yaml(path, node.name)))
    return flat


def _check_node(node: _NodeParams, files: Sequence[Path], overrides: Sequence[tuple[str, str, str]]) -> list[Any]:
    """Check the node's params files, then each (argument, key, value text) override in order, as the node
    would; UsageError naming the argument (or the file) that breaks it. Returns the node's config objects."""
    where = " + ".join(str(p) for p in files)
    try:
        flat = _yaml_params(node, files)
        configs = node.build(flat, where)
    except (ConfigError, yaml.YAMLError) as exc:
        if len(files) < 2:
            raise cli.RunError(f"{where}: {exc}") from exc
        raise cli.UsageError("--profile", str(files[-1]), f"params the {node.name} accepts", cli.one_line(exc)) from exc
    for argument, key, text in overrides:
        given = f"{key}:={text}"
        if key not in node.allowed():
            raise cli.UsageError(argument, given, f"KEY one of {', '.join(node.allowed())}",
                                 f"{node.name} has no parameter {key!r}")
        try:
            flat[key] = yaml.safe_load(text) if text else ""
            configs = node.build(flat, node.name)
        except (ConfigError, yaml.YAMLError) as exc:
            raise cli.UsageError(argument, given, f"a value {node.name} accepts", cli.one_line(exc)) from exc
    return configs


def _overrides(argument: str, params: Sequence[str]) -> list[tuple[str, str, str]]:
    return [(argument, *p.split(":=", 1)) for p in params]


@lru_cache(maxsize=8)
def _load_checkpoint(path: Path, _mtime_ns: int, _size: int) -> None:
    from qdp_policy.core.checkpoint import load_checkpoint  # deferred: torch, needed only for a policy run

    load_checkpoint(path)


def _check_checkpoint(argument: str, text: str, path: Path) -> None:
    """The checkpoint policy_node would load: an existing, loadable qdp checkpoint (torch loads it once)."""
    def load(p: Path) -> None:
        stat = p.stat()
        _load_checkpoint(p.resolve(), stat.st_mtime_ns, stat.st_size)

    cli.apply(argument, cli.loadable_file(load, "a qdp checkpoint (.pt, written by qdp_train)"), str(path), text)


def check(args: argparse.Namespace) -> None:
    """Every value qdp_bringup passes on, checked as sim_node and policy_node will check it, before any process
    starts: UsageError naming the argument, what it was and what is allowed."""
    cfg = config_dir()
    profile = [Path(args.profile)] if args.profile else []
    sim = [("--seed", "seed", str(args.seed)), *_overrides("--sim-param", args.sim_param)]
    _check_node(_sim_params(), [cfg / "sim.yaml", *profile], sim)
    mode = _controller_mode(args)
    if mode not in ("internal", "external"):
        raise cli.UsageError("--profile", str(args.profile), "primitives_node controller: internal or external",
                             f"controller {mode!r} is not a controller mode")
    if mode == "external" and args.separate_arm:
        raise cli.UsageError("--separate-arm", "", "no --separate-arm with --controller external",
                             "in external mode primitives_node is a process of its own already")
    if args.no_policy:
        given = [(a, v) for a, v in (("--interactions", args.interactions), ("--checkpoint", args.checkpoint),
                                     ("--policy-param", " ".join(args.policy_param) or None)) if v is not None]
        if given:
            raise cli.UsageError(given[0][0], str(given[0][1]), "no policy options with --no-policy",
                                 "--no-policy starts no policy_node")
        return
    policy = _overrides("--policy-param", args.policy_param)
    if args.interactions is not None:
        policy.insert(0, ("--interactions", "max_interactions", str(args.interactions)))
    files = [cfg / "policy.yaml", *profile]
    (node_cfg,) = _check_node(_policy_params(), files, policy)
    named = [(argument, text) for argument, key, text in policy if key == "checkpoint"]
    if named:  # a --policy-param checkpoint:= comes after --checkpoint, as graph_specs orders them
        argument, text = named[-1]
    elif args.checkpoint is not None:  # a path given is checked as given, '' included
        if not args.checkpoint:
            raise cli.UsageError("--checkpoint", "", "a path to an existing qdp checkpoint file")
        argument, text = "--checkpoint", args.checkpoint
        node_cfg = dataclasses.replace(node_cfg, checkpoint=args.checkpoint)
    else:
        argument, text = f"policy_node's checkpoint ({' + '.join(map(str, files))})", node_cfg.checkpoint
    _check_checkpoint(argument, text, node_cfg.checkpoint_path())


@cli.entry_point("qdp_bringup")
def main(argv: list[str] | None = None) -> int:
    """`qdp_bringup`: the whole graph until the policy ends the episode (or Ctrl-C)."""
    args = parse_args(argv)
    check(args)
    if cli.check_only():
        return cli.checked("qdp_bringup")
    supervisor = Supervisor(graph_specs(args))
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, _f: supervisor.request_stop(f"{signal.Signals(s).name} received"))
    return supervisor.run(args.timeout_s)


if __name__ == "__main__":
    sys.exit(main())
