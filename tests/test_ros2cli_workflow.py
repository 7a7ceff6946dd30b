"""The how-to of docs/ros2_cli.md, run as written: its ```bash blocks in order, each line a command of the shell it
names ("keeps running" ones in the background, `# shell N: Ctrl-C` a Ctrl-C there), with what each prints
checked. It drives the real graph through `ros2 run`, `topic`, `node`, `param`, `action`, `service` and `bag`,
and reads the graph's bag with an independent decoder (mcap + mcap_ros2) to check its scaled camera_info."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from ros2cli_util import Background, cli_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "ros2_cli.md"
GOAL_TIMEOUT_S = 600.0
HEADER = re.compile(r"^# (every shell|shell (\d+))( \(keeps running\)|: Ctrl-C)?$")


@dataclass(frozen=True)
class Block:
    shell: str
    """'every' or the shell's number."""
    mode: str
    """'run' (each line to its end), 'background' (keeps running) or 'ctrl-c'."""
    commands: tuple[str, ...]


def doc_blocks(text: str) -> list[Block]:
    """The how-to's ```bash blocks (before the reference section), in order."""
    howto = text.split("\n## Reference")[0]
    blocks = []
    for body in re.findall(r"```bash\n(.*?)```", howto, re.S):
        lines = [line for line in body.splitlines() if line.strip()]
        match = HEADER.match(lines[0])
        assert match, f"a how-to block must start with '# shell N' or '# every shell': {lines[0]!r}"
        mode = {None: "run", " (keeps running)": "background", ": Ctrl-C": "ctrl-c"}[match.group(3)]
        blocks.append(Block(match.group(2) or "every", mode, tuple(lines[1:])))
    return blocks


def test_the_doc_has_the_workflow_blocks() -> None:
    blocks = doc_blocks(DOC.read_text())
    commands = [c for b in blocks for c in b.commands]
    assert blocks[0].shell == "every" and blocks[0].commands == ("source .venv/bin/activate",)
    assert commands[1].startswith("ros2 run qdp_bringup qdp_bringup --no-policy")
    for needed in ("ros2 topic list -t", "ros2 topic pub --once", "ros2 topic echo /primitive_status",
                   "ros2 run qdp_policy policy_node", "ros2 bag record", "ros2 bag info", "ros2 bag play",
                   "ros2 action send_goal --feedback", "ros2 param get", "ros2 service call", "qdp_bag_report"):
        assert any(c.startswith(needed) for c in commands), needed
    assert [b.shell for b in blocks if b.mode == "ctrl-c"] == ["3", "1", "4"]


def _statuses(text: str) -> list[dict]:
    docs = []
    for chunk in text.split("---\n"):
        try:
            doc = yaml.safe_load(chunk)
        except yaml.YAMLError:
            continue
        if isinstance(doc, dict) and "goal_id" in doc:
            docs.append(doc)
    return docs


def _final(text: str, goal_id: str) -> dict | None:
    return next((d for d in _statuses(text) if d["goal_id"] == goal_id and d["state"] in (1, 3, 4)), None)


class Workflow:
    """The shells of the how-to: background processes and one-shot commands, in a scratch directory."""

    def __init__(self, tmp: Path, prelude: tuple[str, ...]) -> None:
        self.tmp, self.env = tmp, cli_env()
        self.prelude = " && ".join((f"cd {shlex.quote(str(REPO))}", *prelude, f"cd {shlex.quote(str(tmp))}"))
        self.shells: dict[str, Background] = {}
        self.last: subprocess.CompletedProcess | None = None
        self.echoed_before = 0
        """How many statuses shell 4 had shown before the last command."""

    def _argv(self, command: str) -> list[str]:
        return ["bash", "-c", f"{self.prelude} && exec {command}"]

    def start(self, shell: str, command: str) -> Background:
        self.shells[shell] = Background(self._argv(command), self.tmp / f"shell{shell}.log", self.env, program=None)
        return self.shells[shell]

    def run(self, command: str, timeout_s: float) -> subprocess.CompletedProcess:
        self.last = subprocess.run(self._argv(command), capture_output=True, text=True, env=self.env, timeout=timeout_s)
        assert self.last.returncode == 0, f"{command}\nexit code {self.last.returncode}\n{self.last.stdout[-3000:]}\n" \
                                          f"{self.last.stderr[-3000:]}"
        return self.last

    def ctrl_c(self, shell: str) -> int:
        return self.shells.pop(shell).stop(timeout_s=60.0)

    def close(self) -> None:
        for shell in list(self.shells):
            self.shells[shell].popen.send_signal(signal.SIGINT)
        for shell in list(self.shells):
            self.ctrl_c(shell)


def _check_camera_info_scaled(bag: Path) -> None:
    """The graph's bag through mcap_ros2's decoder: 320 x 180 frames with a camera_info of the same size."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    sizes: dict[str, tuple[int, int]] = {}
    with (bag / f"{bag.name}.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _m, msg in reader.iter_decoded_messages(topics=["/rgb/image_raw", "/rgb/camera_info"]):
            sizes[channel.topic] = (msg.width, msg.height)
            if channel.topic == "/rgb/camera_info":
                fx, cx = msg.k[0], msg.k[2]
    assert sizes["/rgb/image_raw"] == sizes["/rgb/camera_info"] == (320, 180)
    assert 0 < cx < 320 and fx < 320 * 2, "K is in the strided image's pixels"


def _expect(flow: Workflow, command: str) -> None:
    """What the how-to says each command shows, checked once it ran (or started)."""
    out = flow.last.stdout if flow.last is not None else ""
    echo = flow.shells.get("4")
    checks: list[tuple[str, Callable[[], None]]] = [
        ("ros2 run qdp_bringup", lambda: flow.shells["1"].wait_for(
            lambda t: all(x in t for x in ("recording", "starting episode", "rendering")), 300.0,
            "the graph to come up")),
        ("ros2 topic list -t", lambda: _has_lines(out, [
            "/rgb/image_raw [sensor_msgs/msg/Image]", "/rgb/camera_info [sensor_msgs/msg/CameraInfo]",
            "/depth_to_rgb/image_raw [sensor_msgs/msg/Image]", "/primitive_goal [qdp_interfaces/msg/PrimitiveGoal]",
            "/primitive_status [qdp_interfaces/msg/PrimitiveStatus]", "/episode [qdp_interfaces/msg/EpisodeState]"])),
        ("ros2 node list", lambda: _has_lines(out, ["/sim_node", "/primitives_node", "/camera_node",
                                                    "/recorder_node"])),
        ("ros2 param get /sim_node seed", lambda: _equal(out, "Integer value is: 0\n")),
        ("ros2 bag record", lambda: flow.shells["3"].wait_for(
            lambda t: all(f"Subscribed to topic '{x}'" in t
                          for x in ("/primitive_goal", "/primitive_status", "/episode")),
            60.0, "the recorder's subscriptions")),
        ("ros2 topic pub --once -w 3 /primitive_goal qdp_interfaces/msg/PrimitiveGoal \"{header: {frame_id: world}, "
         "goal_id: by-hand,", lambda: _goal_ends(echo, "by-hand", 3, "SUCCEEDED")),
        ("ros2 topic pub --once -w 3 /primitive_goal qdp_interfaces/msg/PrimitiveGoal \"{header: {frame_id: world}, "
         "goal_id: outside,", lambda: _goal_ends(echo, "outside", 1, "outside")),
        ("ros2 action send_goal", lambda: _has_all(out, ["Goal accepted with ID: ", "Feedback:\n    progress: ",
                                                         "Result:\n    status:", "goal_id: by-action",
                                                         "Goal finished with status: SUCCEEDED"])),
        ("ros2 run qdp_policy policy_node", lambda: _policy_goal_ended(echo)),
        ("ros2 service call /reset_episode", lambda: _has_all(out, ["requester: making request: ", "response:\n",
                                                                    "success=True"])),
        ("ros2 bag info runs/ros2_demo/cli_bag", lambda: _bag_info(out, "cli_bag", "/primitive_goal")),
        ("ros2 bag info runs/ros2_demo/graph_bag", lambda: (
            _bag_info(out, "graph_bag", "/rgb/image_raw"),
            _check_camera_info_scaled(flow.tmp / "runs/ros2_demo/graph_bag"))),
        ("ros2 bag play runs/ros2_demo/cli_bag", lambda: _replayed(out, echo, flow.echoed_before)),
        ("qdp_bag_report", lambda: _has_all(out, ["step 0:"]) or None),
    ]
    for prefix, check in checks:
        if command.startswith(prefix):
            check()
            return


def _has_lines(out: str, lines: list[str]) -> None:
    missing = [line for line in lines if line not in out.splitlines()]
    assert not missing, f"missing {missing} in:\n{out}"


def _has_all(out: str, parts: list[str]) -> None:
    missing = [p for p in parts if p not in out]
    assert not missing, f"missing {missing} in:\n{out}"


def _equal(out: str, expected: str) -> None:
    assert out == expected


def _goal_ends(echo: Background, goal_id: str, state: int, reason_or_name: str) -> None:
    echo.wait_for(lambda t: _final(t, goal_id) is not None, GOAL_TIMEOUT_S, f"{goal_id}'s final status")
    final = _final(echo.output(), goal_id)
    assert final["state"] == state, final
    if state == 1:
        assert reason_or_name in final["reason"], final


def _policy_goal_ended(echo: Background) -> None:
    ours = {"by-hand", "outside", "by-action"}
    ended = [d for d in _statuses(echo.output()) if d["goal_id"] not in ours and d["state"] in (1, 3, 4)]
    assert ended, "the policy's goal got no final status"


def _bag_info(out: str, name: str, topic: str) -> None:
    assert out.startswith(f"\nFiles:             {name}.mcap\nBag size:          "), out
    _has_all(out, ["\nStorage id:        mcap\n", "\nROS Distro:        jazzy\n", f"Topic: {topic} | Type: "])


def _replayed(out: str, echo: Background, before: int) -> None:
    """The player published the bag's statuses, and shell 4's echo (transient-local, as primitives_node publishes
    them) received replayed ones: the recorded QoS was kept. The first few may go before the echo matched."""
    played = int(re.search(r"Played (\d+) messages", out).group(1))
    assert played > 0
    echo.wait_for(lambda t: len(_statuses(t)) > before, 60.0, "replayed statuses")
    replayed = _statuses(echo.output())[before:]
    recorded = {"by-hand", "outside"} | {d["goal_id"] for d in _statuses(echo.output())[:before]}
    assert {d["goal_id"] for d in replayed} <= recorded, "only statuses that were recorded come back"


def test_the_how_to_runs_as_written(tmp_path: Path) -> None:
    blocks = doc_blocks(DOC.read_text())
    flow = Workflow(tmp_path, blocks[0].commands)
    try:
        for block in blocks[1:]:
            if block.mode == "ctrl-c":
                shell = flow.shells[block.shell]
                code = flow.ctrl_c(block.shell)
                assert code == 0, f"shell {block.shell} exited {code} after Ctrl-C:\n{shell.output()[-3000:]}"
                continue
            for command in block.commands:
                flow.last = None
                if block.mode == "background":
                    flow.start(block.shell, command)
                    _expect(flow, command)
                    continue
                timeout = 900.0 if "policy_node" in command or "send_goal" in command else 300.0
                # a list is what one process discovered in a few seconds: on a loaded machine it may need another go
                tries = 3 if command.endswith((" list", " list -t")) else 1
                flow.echoed_before = len(_statuses(flow.shells["4"].output())) if "4" in flow.shells else 0
                for attempt in range(tries):
                    flow.run(command, timeout)
                    try:
                        _expect(flow, command)
                        break
                    except AssertionError:
                        if attempt == tries - 1:
                            raise
        assert (tmp_path / "runs/ros2_demo/report.png").is_file()
    finally:
        logs = {s: sh.output()[-2000:] for s, sh in flow.shells.items()}
        flow.close()
        if os.environ.get("QDP_TEST_VERBOSE"):
            print(logs)
