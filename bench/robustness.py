"""The node graph under abuse, against the real processes: goal floods, fuzzed goals, killed nodes, a long run and
a full disk. Prints markdown tables; the last line is `RESULT key=value ...`.

    .venv/bin/python bench/robustness.py [--quick] [--rows flood,fuzz,faults,soak,disk] [--controller both]

flood: N malformed goals at 100 Hz, 500 Hz and as fast as one publisher can, then a valid goal, then a burst of
goals at 100 Hz while it runs. Counted per rate: sent, seen by the recorder (its bag), answered (a final status
for the goal's id), REJECTED with a non-empty reason, executed (an ACCEPTED status; must be 0), the burst's busy
answers, the valid goal's outcome, the graph's processes alive, and primitives_node's own counters (its
`/diagnostics`: goals received, answered, lost by DDS).
fuzz: a seeded sample of random values in every field of PrimitiveGoal over DDS; each must end REJECTED with a
reason or run as a valid goal, with no traceback in primitives_node's log and no process gone.
faults: SIGKILL of one process mid-goal (arm_container, recorder_node, camera_node, sim_node, primitives_node),
then its restart; what the graph did and how long recovery took (wall time to the next goal's answer, sim time of
the restarted sim); in both controller modes (`--controller`; external: arm_container holds sim_node and the
controller's stand-in, primitives_node streams pose targets from its own process).
soak: arm_container + camera + recorder + policy_node for several episodes (ResetEpisode between them); resident
memory of each process at start and end, control rate, resyncs, errors.
disk: recorder_node on a 2 MiB tmpfs that fills up mid-run (root only; skipped otherwise).

`--quick` uses an 8 x 8 cloth, 100 goals per flood, 60 fuzzed goals and a 2 x 2 soak: flood and fuzz take a few
minutes, all rows about 25 minutes on a 2-core machine. The full mode uses the bring-up profile's 12 x 12 cloth,
300 goals per flood, 300 fuzzed goals and a 5 x 10 soak.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # tests/graph_util.py, shared with the tests
from qdp_bringup.core.launch import NodeSpec, arm_container_spec
from qdp_common.paths import config_dir
from qdp_primitives.ros.goal_client import GoalClient

from graph_util import graph_env
from report import table

os.environ.update(graph_env((161, 200)))  # localhost DDS, a domain of this bench's own, unbuffered node output

SEED = 3
WAIT_S = 120.0
GOAL_TIMEOUT_S = 600.0
REJECTED, ACCEPTED, FINAL = 1, 0, (1, 3, 4)
BURST = 20
BURST_HZ = 100.0


# --- goals -----------------------------------------------------------------------------------------------------
def malformed_goals(n: int, prefix: str, rng: np.random.Generator) -> list[Any]:
    """`n` PrimitiveGoal messages, each wrong in one way a new user might get it wrong (cycled, seeded)."""
    from qdp_interfaces.msg import PrimitiveGoal

    def goal(i: int, primitive: str = "dynamic", pick: tuple = (0.5, 0.0, 0.0), place: tuple = (0.65, 0.0, 0.0),
             **params: float) -> PrimitiveGoal:
        msg = PrimitiveGoal(goal_id=f"{prefix}-{i}", primitive=primitive)
        msg.pick_world.x, msg.pick_world.y, msg.pick_world.z = (float(c) for c in pick)
        msg.place_world.x, msg.place_world.y, msg.place_world.z = (float(c) for c in place)
        for key, value in params.items():
            setattr(msg, key, float(value))
        return msg

    far = float(rng.uniform(2.0, 50.0))
    kinds: list[Callable[[int], PrimitiveGoal]] = [
        lambda i: goal(i, "fold", mid_speed_mps=0.5),                               # unknown primitive
        lambda i: goal(i, "Dynamic", mid_speed_mps=0.5),                            # mistyped
        lambda i: goal(i, "dynamic ", mid_speed_mps=0.5),
        lambda i: goal(i, pick=(math.nan, 0.0, 0.0), mid_speed_mps=0.5),            # NaN coordinate
        lambda i: goal(i, place=(0.6, math.inf, 0.0), mid_speed_mps=0.5),           # infinite coordinate
        lambda i: goal(i, pick=(far, 0.0, 0.0), mid_speed_mps=0.5),                 # outside the workspace
        lambda i: goal(i, place=(0.5, 0.0, 1.5), mid_speed_mps=0.5),                # out of reach (above)
        lambda i: goal(i, "pick_and_place", lift_height_m=0.15, duration_s=10.0),   # off its parameter set
        lambda i: goal(i, "drag", duration_s=10.0, mid_speed_mps=0.5),              # parameter of another primitive
        lambda i: goal(i, "x" * 10_000),                                            # a 10 000-character string
        lambda i: goal(i, "drag", duration_s=-10.0),                                # negative duration
        lambda i: goal(i, mid_speed_mps=math.nan),                                  # NaN parameter
    ]
    msgs = [kinds[i % len(kinds)](i) for i in range(n)]
    msgs[len(kinds) - 1].goal_id += "-" + "y" * 10_000  # a 10 000-character goal id too
    return msgs


def fuzzed_goals(n: int, prefix: str, rng: np.random.Generator) -> list[Any]:
    """`n` PrimitiveGoal messages with random values in their fields (seeded): a valid dynamic fling near the
    cloth with no field, one field or every field replaced by a random value (strings, NaN, infinities, huge or
    tiny numbers, other frames, int32 extremes in the pixel fields)."""
    fields = ("primitive", "frame_id", "pick.x", "pick.y", "pick.z", "place.x", "place.y", "place.z",
              "lift_height_m", "duration_s", "mid_speed_mps")

    def number() -> float:
        return float([math.nan, math.inf, -math.inf, rng.normal(0, 1e6), rng.uniform(-1, 1), 0.0, 1e-300][
            int(rng.integers(7))])

    def text() -> str:
        return ["dynamic", "drag", "pick_and_place", "", "DRAG", "\u00e9\u4e2d", "a" * int(rng.integers(1, 3000))][
            int(rng.integers(7))]

    msgs = []
    for i in range(n):
        msg = valid_goal(f"{prefix}-{i}")
        msg.pick_world.y = float(rng.uniform(-0.05, 0.05))
        replaced = [] if rng.random() < 0.1 else list(fields) if rng.random() < 0.2 else [fields[int(rng.integers(11))]]
        for name in replaced:
            if name == "primitive":
                msg.primitive = text()
            elif name == "frame_id":
                msg.header.frame_id = ["map", "World", "w" * 500][int(rng.integers(3))]
            elif "." in name:
                point, axis = name.split(".")
                setattr(msg.pick_world if point == "pick" else msg.place_world, axis, number())
            else:
                setattr(msg, name, number())
        msg.pick_u, msg.pick_v, msg.place_u, msg.place_v = (int(v) for v in rng.integers(-2**31, 2**31 - 1, 4))
        msgs.append(msg)
    return msgs


def valid_goal(goal_id: str) -> Any:
    """A dynamic fling of the seed-3 cloth (it lies around the workspace's centre) 0.15 m along x."""
    from qdp_primitives.core.primitives import PrimitiveGoal
    from qdp_primitives.ros.convert import goal_msg

    pick = np.array([0.50, 0.0, 0.0])
    return goal_msg(PrimitiveGoal("dynamic", pick, pick + np.array([0.15, 0.0, 0.0]), mid_speed_mps=0.5), goal_id, 0)


# --- the graph -------------------------------------------------------------------------------------------------
@dataclass
class Proc:
    spec: NodeSpec
    log: Path
    popen: subprocess.Popen

    def alive(self) -> bool:
        return self.popen.poll() is None

    def rss_mib(self) -> float:
        try:
            text = Path(f"/proc/{self.popen.pid}/status").read_text()
        except OSError:
            return math.nan
        match = re.search(r"VmRSS:\s+(\d+) kB", text)
        return int(match[1]) / 1024 if match else math.nan


@dataclass
class Graph:
    """Node processes and a client node in this process (deep status and diagnostics readers: the client is
    never where a status is lost)."""

    tmp: Path
    grid: int
    procs: dict[str, Proc] = field(default_factory=dict)
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    joints: list = field(default_factory=list)
    """(monotonic time, max |joint velocity| [rad/s]) of each joint_states message."""

    def __post_init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from qdp_common.ros import qos

        self.client = GoalClient(f"robustness_client_{os.getpid()}")
        self.node, self.pub = self.client.node, self.client.pub
        self.statuses, self.episode = self.client.statuses, self.client.episodes
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, qos.EVENTS)
        self.node.create_subscription(JointState, "joint_states", self._on_joints, qos.SENSOR)

    def _on_joints(self, msg: Any) -> None:
        self.joints.append((time.monotonic(), float(np.max(np.abs(msg.velocity))) if len(msg.velocity) else 0.0))
        del self.joints[:-5000]

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def start(self, spec: NodeSpec) -> Proc:
        log = self.tmp / f"{spec.name}_{time.time_ns()}.log"
        with log.open("w") as fh:
            popen = subprocess.Popen(spec.command(), stdout=fh, stderr=subprocess.STDOUT)
        self.procs[spec.name] = Proc(spec, log, popen)
        return self.procs[spec.name]

    def arm_spec(self) -> NodeSpec:
        cfg = config_dir()
        return arm_container_spec((cfg / "sim.yaml", cfg / "primitives.yaml", cfg / "bringup.yaml"),
                                  (f"physics.grid_per_edge:={self.grid}", f"seed:={SEED}"))

    def recorder_spec(self, bag: Path, *params: str) -> NodeSpec:
        return NodeSpec("recorder_node", "qdp_bringup", "recorder_node", (config_dir() / "recorder.yaml",),
                        (f"bag_path:={bag}", "drain_s:=3.0", *params))

    def camera_spec(self) -> NodeSpec:
        return NodeSpec("camera_node", "qdp_perception", "camera_node", (config_dir() / "camera.yaml",),
                        ("image_scale:=0.25", "rate_hz:=2.0"))

    def spin(self, timeout_s: float = 0.02) -> None:
        self.client.spin(timeout_s)

    def wait(self, cond: Callable[[], Any], what: str, timeout_s: float = WAIT_S) -> Any:
        return self.client.wait(cond, what, timeout_s)

    def ready(self, readers: int) -> None:
        self.wait(lambda: self.episode and self.pub.get_subscription_count() >= readers,
                  f"the episode and {readers} readers of primitive_goal")

    def final(self, goal_id: str) -> Any:
        return self.client.status(goal_id)

    def send(self, msgs: list, rate_hz: float | None) -> float:
        """Publish `msgs` at `rate_hz` (None: as fast as the publisher goes), spinning between; the rate reached."""
        t0 = time.perf_counter()
        for i, msg in enumerate(msgs):
            self.pub.publish(msg)
            if rate_hz is not None:
                while time.perf_counter() < t0 + (i + 1) / rate_hz:
                    self.spin(0.0)
        return len(msgs) / max(time.perf_counter() - t0, 1e-9)

    def answers(self, ids: list[str], timeout_s: float) -> dict[str, Any]:
        """Final statuses of `ids` after waiting up to `timeout_s` for all of them, and for the statuses to stop."""
        wanted = set(ids)
        deadline = time.monotonic() + timeout_s
        quiet_since = time.monotonic()
        count = len(self.statuses)
        while time.monotonic() < deadline:
            self.spin(0.05)
            if len(self.statuses) != count:
                count, quiet_since = len(self.statuses), time.monotonic()
            done = {s.goal_id for s in self.statuses if s.state in FINAL} & wanted
            if done == wanted or time.monotonic() - quiet_since > 10.0:
                break
        return {s.goal_id: s for s in self.statuses if s.goal_id in wanted and s.state in FINAL}

    def stop(self, name: str, sig: int = signal.SIGINT) -> None:
        proc = self.procs[name]
        if proc.alive():
            proc.popen.send_signal(sig)
            try:
                proc.popen.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.popen.kill()
                proc.popen.wait(timeout=30)

    def close(self) -> None:
        for name in list(self.procs):
            self.stop(name)
        self.client.close()


def bag_goal_ids(bag: Path) -> list[str]:
    from qdp_bringup.core.bag import open_reader

    with open_reader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/primitive_goal"]
        return [reader.deserialize(raw, c.msgtype).goal_id for c, _t, raw in reader.messages(conns)]


# --- rows ------------------------------------------------------------------------------------------------------
def flood(tmp: Path, grid: int, n: int) -> list[dict]:
    rng = np.random.default_rng(SEED)
    bag = tmp / "bag_flood"
    graph = Graph(tmp, grid)
    rows = []
    try:
        graph.start(graph.arm_spec())
        graph.start(graph.recorder_spec(bag))
        graph.ready(2)
        sent_ids: dict[str, list[str]] = {}
        for label, rate in (("100 Hz", 100.0), ("500 Hz", 500.0), ("max", None)):
            tag = label.replace(" ", "").lower()
            msgs = malformed_goals(n, f"flood{tag}", rng)
            reached = graph.send(msgs, rate)
            ids = [m.goal_id for m in msgs]
            got = graph.answers(ids, 300.0)
            valid = valid_goal(f"valid{tag}")
            graph.pub.publish(valid)
            graph.wait(lambda v=valid: any(s.goal_id == v.goal_id and s.state == 2 for s in graph.statuses),
                       "the valid goal to run", 120.0)
            burst = malformed_goals(BURST, f"busy{tag}", rng)
            for m in burst:  # well-formed goals too: busy, not malformed, is the answer they must get
                m.primitive, m.pick_world.x, m.mid_speed_mps = "dynamic", 0.5, 0.5
                m.pick_world.y = m.pick_world.z = m.place_world.y = m.place_world.z = 0.0
                m.place_world.x, m.lift_height_m, m.duration_s = 0.65, 0.0, 0.0
                m.goal_id = m.goal_id[:40]
            graph.send(burst, BURST_HZ)
            burst_ids = [m.goal_id for m in burst]
            burst_got = graph.answers(burst_ids, 300.0)
            outcome = graph.wait(lambda v=valid: graph.final(v.goal_id), "the valid goal to end", GOAL_TIMEOUT_S)
            executed = {s.goal_id for s in graph.statuses if s.state == ACCEPTED and s.goal_id in set(ids)}
            sent_ids[tag] = ids + burst_ids
            rows.append({"rate": label, "reached_hz": reached, "sent": len(ids), "answered": len(got),
                         "rejected_with_reason": sum(1 for s in got.values() if s.state == REJECTED and s.reason),
                         "executed": len(executed), "burst_sent": len(burst_ids), "burst_answered": len(burst_got),
                         "busy": sum(1 for s in burst_got.values()
                                     if s.state == REJECTED and s.reason.startswith("busy")),
                         "valid": {3: "SUCCEEDED", 4: "FAILED", 1: "REJECTED"}[outcome.state] +
                                  (f" ({outcome.reason})" if outcome.reason else "")})
        deadline = time.monotonic() + 10.0  # the diagnostics sent after the last answer
        while (graph.diagnostics.get("primitives_node", {}).get("goals pending", "") != "0"
               and time.monotonic() < deadline):
            graph.spin(0.1)
        diag = dict(graph.diagnostics.get("primitives_node", {}))
        alive = sum(p.alive() for p in graph.procs.values())
        graph.stop("recorder_node")
        in_bag = bag_goal_ids(bag)
        for row in rows:
            tag = row["rate"].replace(" ", "").lower()
            row["in_bag"] = sum(1 for g in in_bag if g in set(sent_ids[tag][:row["sent"]]))
            row["alive"] = f"{alive}/2"
            row["diag"] = diag
    finally:
        graph.close()
    return rows


def fuzz(tmp: Path, grid: int, n: int) -> dict:
    """A seeded sample of fuzzed goals at 20 Hz; every one must end REJECTED with a reason or run as a valid goal."""
    graph = Graph(tmp, grid)
    try:
        arm = graph.start(graph.arm_spec())
        graph.ready(1)
        msgs = fuzzed_goals(n, "fuzz", np.random.default_rng(SEED))
        graph.send(msgs, 20.0)
        ids = [m.goal_id for m in msgs]
        got = graph.answers(ids, GOAL_TIMEOUT_S)
        accepted = {s.goal_id for s in graph.statuses if s.state == ACCEPTED and s.goal_id in set(ids)}
        log = arm.log.read_text()
        return {"sent": n, "answered": len(got),
                "rejected_with_reason": sum(1 for s in got.values() if s.state == REJECTED and s.reason),
                "rejected_without_reason": sum(1 for s in got.values() if s.state == REJECTED and not s.reason),
                "executed": len(accepted), "executed_ok": sum(1 for g in accepted if g in got and got[g].state == 3),
                "tracebacks": log.count("Traceback"), "alive": int(arm.alive())}
    finally:
        graph.close()


def _lease_s(graph: Graph, cond: Callable[[], bool], timeout_s: float = 60.0) -> float:
    """Wall time until `cond` holds (a vanished node's endpoints dropped from this client's view of the graph)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and not cond():
        graph.spin(0.05)
    return time.monotonic() - t0 if cond() else math.inf


def _running(graph: Graph, goal_id: str) -> None:
    graph.pub.publish(valid_goal(goal_id))
    graph.wait(lambda: any(s.goal_id == goal_id and s.state == 2 for s in graph.statuses), f"{goal_id} to run", 120.0)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.0:  # well into the motion
        graph.spin(0.05)


FAULT_VICTIMS = {"internal": ("arm_container", "recorder_node", "camera_node", "sim_node", "primitives_node"),
                 "external": ("arm_container", "primitives_node", "recorder_node", "camera_node")}
"""The processes killed per controller mode. internal: arm_container holds sim_node and primitives_node (the lockstep
in memory); to kill one of the two they run as separate processes. external: arm_container holds sim_node and the
robot controller's stand-in, primitives_node runs in its own process (as on a real cell)."""


def fault(tmp: Path, grid: int, victim: str, controller: str = "internal") -> dict:
    """SIGKILL `victim` mid-goal, restart it; what the graph did and how long it took to answer again."""
    from qdp_bringup.core.bag import repair

    if victim not in FAULT_VICTIMS[controller]:
        raise ValueError(f"victim {victim!r} is not a process of the {controller} graph: {FAULT_VICTIMS[controller]}")
    external = controller == "external"
    separate = victim in ("sim_node", "primitives_node") and not external
    graph = Graph(tmp, grid)
    bag = tmp / f"bag_fault_{controller}_{victim}"
    cfg = config_dir()
    sim_params = (f"physics.grid_per_edge:={grid}", f"seed:={SEED}")
    if external:
        arm = [arm_container_spec((cfg / "sim.yaml", cfg / "bringup.yaml"), sim_params, controller="external"),
               NodeSpec("primitives_node", "qdp_primitives", "primitives_node",
                        (cfg / "primitives.yaml", cfg / "bringup.yaml"), ("controller:=external",))]
    elif separate:
        arm = [NodeSpec("sim_node", "qdp_franka_sim", "sim_node", (cfg / "sim.yaml", cfg / "bringup.yaml"), sim_params),
               NodeSpec("primitives_node", "qdp_primitives", "primitives_node",
                        (cfg / "primitives.yaml", cfg / "bringup.yaml"))]
    else:
        arm = [graph.arm_spec()]
    specs = arm + [graph.camera_spec(), graph.recorder_spec(bag)]
    row: dict[str, Any] = {"victim": victim, "controller": controller}
    try:
        for spec in specs:
            graph.start(spec)
        graph.ready(2)
        _running(graph, "before")
        node = graph.node
        writers0 = node.count_publishers("/primitive_status")
        readers0 = node.count_subscribers("/primitive_goal")
        images0 = node.count_publishers("/rgb/image_raw")
        graph.procs[victim].popen.send_signal(signal.SIGKILL)
        graph.procs[victim].popen.wait(timeout=30)
        t_kill = time.monotonic()
        lease = {"arm_container": (lambda: node.count_publishers("/clock") == 0) if external else
                 (lambda: node.count_publishers("/primitive_status") < writers0),
                 "primitives_node": lambda: node.count_publishers("/primitive_status") < writers0,
                 "recorder_node": lambda: node.count_subscribers("/primitive_goal") < readers0,
                 "camera_node": lambda: node.count_publishers("/rgb/image_raw") < images0,
                 "sim_node": lambda: node.count_publishers("/clock") == 0}[victim]
        row["lease_s"] = _lease_s(graph, lease)
        while time.monotonic() < t_kill + 3.0:
            graph.spin(0.05)
        held = [v for t, v in graph.joints if t_kill + 1.0 <= t <= t_kill + 3.0]
        row["arm"] = (f"max joint speed {max(held):.3f} rad/s 1-3 s after the kill" if held
                      else "gone with the sim (no joint states)")
        owner_died = victim == "primitives_node" or victim == "arm_container" and not external  # none to answer
        final = graph.wait(lambda: graph.final("before") or (owner_died and time.monotonic() - t_kill > 5 and "none"),
                           "the running goal's end", GOAL_TIMEOUT_S)
        if final != "none" and final.state == 3:
            row["arm"] = "ran on: its goal went on"
        row["goal"] = "no final status: its node died with it" if final == "none" else (
            {3: "SUCCEEDED", 4: "FAILED"}.get(final.state, "?") + (f": {final.reason}" if final.reason else ""))
        t_restart = time.monotonic()
        # A restarted recorder records into a new bag (bags are never overwritten); the killed one is repaired.
        graph.start(graph.recorder_spec(bag.with_name(bag.name + "_restarted")) if victim == "recorder_node"
                    else graph.procs[victim].spec)
        graph.wait(lambda: graph.pub.get_subscription_count() >= 2, "the goal readers again", WAIT_S)
        if victim in ("arm_container", "sim_node"):
            graph.episode.clear()
            graph.wait(lambda: graph.episode, "the restarted sim's episode", WAIT_S)
        if victim == "camera_node":
            seen: list = []
            from sensor_msgs.msg import Image

            from qdp_common.ros import qos
            graph.node.create_subscription(Image, "rgb/image_raw", seen.append, qos.SENSOR)
            graph.wait(lambda: seen, "images from the restarted camera", WAIT_S)
        graph.pub.publish(valid_goal("after"))
        answer = graph.wait(lambda: next((s for s in graph.statuses if s.goal_id == "after" and s.state in (0, 1)),
                                         None),
                            "the next goal's answer", WAIT_S)
        row["recovery_wall_s"] = time.monotonic() - t_restart
        row["next_goal"] = "ACCEPTED" if answer.state == ACCEPTED else f"REJECTED: {answer.reason}"
        row["sim_s"] = (answer.header.stamp.sec + answer.header.stamp.nanosec * 1e-9) if victim in (
            "arm_container", "sim_node") else math.nan
        done = graph.wait(lambda: graph.final("after"), "the next goal's end", GOAL_TIMEOUT_S)
        row["next_goal"] += " -> " + {3: "SUCCEEDED", 4: "FAILED", 1: "REJECTED"}[done.state]
        row["alive"] = f"{sum(p.alive() for p in graph.procs.values())}/{len(graph.procs)}"
        graph.stop("recorder_node")
        if victim == "recorder_node":
            result = repair(bag)
            row["bag"] = f"killed bag repaired: {result.messages} messages, {len(bag_goal_ids(bag))} goals readable"
        else:
            row["bag"] = f"readable: {len(bag_goal_ids(bag))} goals"
    finally:
        graph.close()
    return row


def soak(tmp: Path, grid: int, episodes: int, per_episode: int) -> dict:
    """The main job's graph for episodes x per_episode interactions, ResetEpisode between episodes."""
    from qdp_interfaces.srv import ResetEpisode

    graph = Graph(tmp, grid)
    bag = tmp / "bag_soak"
    cfg = config_dir()
    policy = NodeSpec("policy_node", "qdp_policy", "policy_node", (cfg / "policy.yaml", cfg / "bringup.yaml"),
                      (f"max_interactions:={per_episode}",))
    rss: dict[str, list[float]] = {}
    errors = 0
    try:
        for spec in (graph.arm_spec(), graph.camera_spec(), graph.recorder_spec(bag)):
            graph.start(spec)
        graph.ready(2)
        reset = graph.node.create_client(ResetEpisode, "reset_episode")
        graph.wait(lambda: reset.service_is_ready(), "reset_episode", WAIT_S)
        t0 = time.monotonic()
        for episode in range(episodes):
            if episode:
                future = reset.call_async(ResetEpisode.Request(seed=SEED + episode))
                graph.wait(future.done, "the reset", WAIT_S)
                if not future.result().success:
                    errors += 1
            proc = graph.start(policy)
            deadline = time.monotonic() + per_episode * GOAL_TIMEOUT_S
            while proc.alive() and time.monotonic() < deadline:
                graph.spin(0.1)
            errors += proc.popen.poll() not in (0,)
            if episode == 0 or episode == episodes - 1:
                for name, p in graph.procs.items():
                    if name != "policy_node":
                        rss.setdefault(name, []).append(p.rss_mib())
        wall = time.monotonic() - t0
        finals = [s for s in graph.statuses if s.state in FINAL]
        arm_log = graph.procs["arm_container"].log.read_text()
        runs = re.findall(r"(\d+) control steps over ([\d.]+) s of sim time in [\d.]+ s of wall time, (\d+) resyncs",
                          arm_log)
        steps, sim_s = sum(int(r[0]) for r in runs), sum(float(r[1]) for r in runs)
        errors += sum(p.log.read_text().count("Traceback") for p in graph.procs.values())
    finally:
        graph.close()
    return {"episodes": episodes, "interactions": len(finals), "succeeded": sum(s.state == 3 for s in finals),
            "rss": rss, "control_hz": steps / sim_s if sim_s else math.nan, "resyncs": sum(int(r[2]) for r in runs),
            "errors": errors, "wall_s": wall}


def disk_full(tmp: Path, grid: int) -> dict:
    """recorder_node on a 2 MiB tmpfs with every camera frame recorded: the disk fills mid-run."""
    if os.geteuid() != 0:
        return {"skipped": "needs root to mount a tmpfs"}
    from qdp_bringup.core.bag import open_reader, repair

    mount = tmp / "small_fs"
    mount.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], check=True)
    graph = Graph(tmp, grid)
    row: dict[str, Any] = {}
    try:
        graph.start(graph.arm_spec())
        graph.start(NodeSpec("camera_node", "qdp_perception", "camera_node", (config_dir() / "camera.yaml",),
                             ("image_scale:=0.5", "rate_hz:=5.0")))
        rec = graph.start(graph.recorder_spec(mount / "bag", "image_period_s:=0.0"))
        graph.ready(2)
        deadline = time.monotonic() + 180
        while rec.alive() and "No space left" not in rec.log.read_text() and time.monotonic() < deadline:
            graph.spin(0.1)
        log = rec.log.read_text()
        line = next((line for line in log.splitlines() if "No space left" in line or "FATAL" in line), "")
        match = re.search(r"(?:bag \S+: |FATAL: )([^.]*)", line)  # the message without the log prefix and path
        row["error"] = match[1] if match else "none within 180 s"
        row["recorder alive after the error"] = int(rec.alive())
        graph.pub.publish(valid_goal("after-full"))
        answer = graph.wait(lambda: graph.final("after-full"), "a goal with the disk full", GOAL_TIMEOUT_S)
        row["goal_after"] = {3: "SUCCEEDED", 4: "FAILED", 1: "REJECTED"}[answer.state]
        graph.stop("recorder_node")
        row["recorder_exit"] = rec.popen.returncode
        bagdir = mount / "bag"
        if not (bagdir / "metadata.yaml").is_file():  # the recorder's advice: repair a copy where there is space
            copy = tmp / "bag_disk_full_copy"
            shutil.copytree(bagdir, copy)
            row["repaired copy"] = f"{repair(copy).messages} messages"
            bagdir = copy
        with open_reader([bagdir]) as reader:
            row["readable"] = sum(1 for _ in reader.messages())
        subprocess.run(["umount", str(mount)], check=False)
        row["alive"] = int(graph.procs["arm_container"].alive()) + int(graph.procs["camera_node"].alive())
    finally:
        graph.close()
        if os.path.ismount(mount):
            subprocess.run(["umount", str(mount)], check=False)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="8 x 8 cloth, fewer goals (a few minutes)")
    parser.add_argument("--rows", default="flood,fuzz,faults,soak,disk", help="comma-separated rows to run")
    parser.add_argument("--controller", choices=("internal", "external", "both"), default="both",
                        help="the faults row's controller mode(s): primitives_node's own law in lockstep, or the "
                             "robot's controller streamed pose targets (default: both)")
    args = parser.parse_args()
    rows = set(args.rows.split(","))
    tmp = Path("/tmp") / f"bench_robustness_{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    grid = 8 if args.quick else 12
    result: dict[str, Any] = {"mode": "quick" if args.quick else "full", "grid": grid}
    if "flood" in rows:
        fl = flood(tmp, grid, 100 if args.quick else 300)
        table(f"Flood: malformed goals, then a valid goal, then {BURST} goals at {BURST_HZ:g} Hz while it runs "
              f"(arm_container + recorder_node, grid {grid})",
              ["rate", "reached [Hz]", "sent", "in the bag", "answered", "REJECTED with a reason", "executed",
               "burst answered", "busy", "valid goal", "alive"],
              [[r["rate"], f"{r['reached_hz']:.0f}", f"{r['sent']}", f"{r['in_bag']}", f"{r['answered']}",
                f"{r['rejected_with_reason']}", f"{r['executed']}", f"{r['burst_answered']}/{r['burst_sent']}",
                f"{r['busy']}", r["valid"], r["alive"]] for r in fl])
        print(f"primitives_node's diagnostics after the floods: {json.dumps(fl[-1]['diag'])}")
        result["flood_sent"] = sum(r["sent"] + r["burst_sent"] for r in fl)
        result["flood_answered"] = sum(r["answered"] + r["burst_answered"] for r in fl)
        result["flood_executed"] = sum(r["executed"] for r in fl)
        result["flood_lost_by_dds"] = fl[-1]["diag"].get("goals lost by DDS", "?")
    if "fuzz" in rows:
        fz = fuzz(tmp, grid, 60 if args.quick else 300)
        table(f"Fuzz: seeded random values in every field of PrimitiveGoal at 20 Hz (arm_container, grid {grid})",
              ["sent", "answered", "REJECTED with a reason", "REJECTED without one", "executed (valid)",
               "executed: SUCCEEDED", "tracebacks in the log", "arm_container alive"],
              [[str(fz[k]) for k in ("sent", "answered", "rejected_with_reason", "rejected_without_reason", "executed",
                                     "executed_ok", "tracebacks", "alive")]])
        result.update(fuzz_sent=fz["sent"], fuzz_answered=fz["answered"], fuzz_tracebacks=fz["tracebacks"])
    if "faults" in rows:
        modes = ("internal", "external") if args.controller == "both" else (args.controller,)
        recovered = total = 0
        for mode in modes:
            fs = [fault(tmp, grid, v, mode) for v in FAULT_VICTIMS[mode]]
            where = ("sim_node and primitives_node as separate processes, the others with arm_container"
                     if mode == "internal" else
                     "arm_container: sim_node and the controller's stand-in; primitives_node in its own process")
            table(f"Faults, controller: {mode}: SIGKILL mid-goal, then a restart (grid {grid}; {where})",
                  ["killed", "endpoints gone after [s wall]", "the arm", "the running goal",
                   "restart to next answer [s wall]",
                   "restarted sim's clock then [s]", "next goal", "bag", "alive at the end"],
                  [[r["victim"], f"{r['lease_s']:.1f}", r["arm"], r["goal"], f"{r['recovery_wall_s']:.1f}",
                    "-" if math.isnan(r["sim_s"]) else f"{r['sim_s']:.2f}", r["next_goal"], r["bag"], r["alive"]]
                   for r in fs])
            recovered += sum(r["next_goal"].endswith("SUCCEEDED") for r in fs)
            total += len(fs)
        result["faults_recovered"] = recovered
        result["faults"] = total
    if "soak" in rows:
        episodes, per = (2, 2) if args.quick else (5, 10)
        sk = soak(tmp, grid, episodes, per)
        growth = {n: (v[-1] - v[0]) / v[0] for n, v in sk["rss"].items() if len(v) == 2 and v[0] > 0}
        table(f"Soak: arm_container + camera + recorder + policy_node, {episodes} episodes x {per} interactions "
              f"(ResetEpisode between), grid {grid}; resident memory after the first and the last episode",
              ["process", "RSS after episode 1 [MiB]", "RSS at the end [MiB]", "growth"],
              [[n, f"{v[0]:.0f}", f"{v[-1]:.0f}", f"{100 * growth.get(n, math.nan):+.1f} %"]
               for n, v in sk["rss"].items()])
        print(f"soak: {sk['interactions']} interactions ({sk['succeeded']} SUCCEEDED) in {sk['wall_s']:.0f} s wall, "
              f"control rate {sk['control_hz']:.0f} Hz sim, {sk['resyncs']} resyncs, {sk['errors']} errors")
        result.update(soak_interactions=sk["interactions"], soak_errors=sk["errors"],
                      soak_max_rss_growth=f"{max(growth.values(), default=math.nan):.3f}")
    if "disk" in rows:
        dk = disk_full(tmp, grid)
        table("Disk full: recorder_node on a 2 MiB tmpfs, every camera frame recorded",
              ["what", "outcome"], [[k, str(v)] for k, v in dk.items()])
        result["disk_readable"] = dk.get("readable", "?")
    print("\nRESULT " + " ".join(f"{k}={v}" for k, v in result.items()))


if __name__ == "__main__":
    main()
