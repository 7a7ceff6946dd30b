"""qdp's `ros2` without DDS: `ros2 run` resolution and exit codes, pkg and interface verbs, YAML -> message
filling and echo's YAML, `ros2 bag info`'s layout, every bad input of these, and the hand-over to a real ros2cli."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from graph_util import proc_stat, stop_popen

VENV_BIN = Path(sys.prefix) / "bin"
ROS2 = str(VENV_BIN / "ros2")


def ros2(*args: str, env: dict[str, str] | None = None, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    full = dict(os.environ if env is None else env)
    full.setdefault("QDP_ROS2CLI", "1")
    return subprocess.run([ROS2, *args], capture_output=True, text=True, env=full, timeout=timeout_s)


def _fake_prefix(root: Path, package: str, executables: dict[str, str]) -> Path:
    """An install prefix with `package` in its ament index and the given scripts under lib/<package>/."""
    index = root / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True, exist_ok=True)
    (index / package).write_text("")
    for rel, body in executables.items():
        path = root / "lib" / package / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("#!/bin/sh\n" + body + "\n")
        path.chmod(0o755)
    return root


@pytest.fixture
def prefixes(tmp_path: Path) -> dict[str, str]:
    first = _fake_prefix(tmp_path / "a", "demo", {"hello": 'echo "hello $*"; exit 3', "tools/dup": "exit 0",
                                                  "dup": "exit 0"})
    second = _fake_prefix(tmp_path / "b", "demo", {"only_in_b": "exit 0"})
    _fake_prefix(second, "other", {"tool": "exit 0"})
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(first), str(second)])
    return env


def test_run_uses_the_first_prefix_passes_arguments_and_the_exit_code(prefixes: dict[str, str]) -> None:
    result = ros2("run", "demo", "hello", "a", "--ros-args", "-p", "x:=1", env=prefixes)
    assert result.returncode == 3, result.stderr
    assert result.stdout == "hello a --ros-args -p x:=1\n"
    prefixed = ros2("run", "--prefix", "echo PREFIX", "demo", "hello", env=prefixes)
    assert prefixed.returncode == 0 and prefixed.stdout.startswith("PREFIX ") and "/a/lib/demo/hello" in prefixed.stdout


def _start_run(tmp_path: Path, script: str, ready: str, **popen: object) -> tuple[subprocess.Popen, Path]:
    """`ros2 run demo x` of a fake package whose `x` is `script`, its output in a file, once it printed `ready`."""
    env = dict(os.environ, QDP_ROS2CLI="1", AMENT_PREFIX_PATH=str(_fake_prefix(tmp_path / "p", "demo", {"x": script})))
    log = tmp_path / "out.txt"
    with log.open("w") as fh:
        proc = subprocess.Popen([ROS2, "run", "demo", "x"], stdout=fh, stderr=subprocess.STDOUT, env=env, **popen)
    for _ in range(300):
        if ready in log.read_text() or proc.poll() is not None:
            break
        time.sleep(0.1)
    if ready not in log.read_text():
        proc.kill()
        proc.wait(timeout=10)
        raise AssertionError(log.read_text())
    return proc, log


def test_run_forwards_ctrl_c_even_when_started_with_sigint_ignored(tmp_path: Path) -> None:
    """A non-interactive shell starts a background job with SIGINT ignored (and CI may run so); `ros2 run` still
    hands a SIGINT sent to it to the executable, whose own handler then ends it."""
    waiter = ("exec python3 -c 'import signal, sys, time\n"
              "signal.signal(signal.SIGINT, lambda *_: (print(\"got INT\", flush=True), sys.exit(7)))\n"
              "print(\"ready\", flush=True)\n"
              "[time.sleep(0.1) for _ in range(600)]'")
    proc, log = _start_run(tmp_path, waiter, "ready", preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 7, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert "got INT" in log.read_text()


def _alive(pid: int) -> bool:
    fields = proc_stat(pid)
    return fields is not None and fields[0] != "Z"


def test_a_run_that_ignores_ctrl_c_is_killed_with_everything_below_it(tmp_path: Path) -> None:
    """The tests' stop_popen: a `ros2 run` whose executable ignores SIGINT is SIGKILLed after its grace period, and
    so is every process below it, also one in a session of its own (as qdp_bringup starts its nodes)."""
    stuck = ("exec python3 -c 'import signal, subprocess, time\n"
             "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
             "a, b = subprocess.Popen([\"sleep\", \"300\"]), subprocess.Popen([\"sleep\", \"301\"], "
             "start_new_session=True)\n"
             "print(\"pids\", a.pid, b.pid, flush=True)\n"
             "time.sleep(300)'")
    proc, log = _start_run(tmp_path, stuck, "pids")
    pids = [int(p) for p in log.read_text().split("pids", 1)[1].split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids), log.read_text()
    assert stop_popen(proc, signal.SIGINT, timeout_s=2.0) == -signal.SIGKILL
    for _ in range(100):
        if not any(_alive(p) for p in pids):
            break
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids), [Path(f"/proc/{p}/cmdline").read_text() for p in pids if _alive(p)]


@pytest.mark.parametrize(("args", "message"), [
    (("nopkg", "x"), "Package 'nopkg' not found"),
    (("demo", "only_in_b"), "No executable found"),  # the first prefix holding the package decides, as in ros2cli
    (("demo", "nothing"), "No executable found"),
    (("demo", "dup"), "Multiple executables found:"),
])
def test_run_errors_are_ros2clis(prefixes: dict[str, str], args: tuple[str, str], message: str) -> None:
    result = ros2("run", *args, env=prefixes)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith(message), result.stderr


def test_every_command_keeps_dds_on_localhost(prefixes: dict[str, str]) -> None:
    env = dict(prefixes)
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    _fake_prefix(Path(env["AMENT_PREFIX_PATH"].split(os.pathsep)[0]), "demo",
                 {"env": 'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE $FASTRTPS_DEFAULT_PROFILES_FILE"'})
    range_, profile = ros2("run", "demo", "env", env=env).stdout.split()
    assert range_ == "LOCALHOST" and profile.endswith("fastdds_localhost.xml"), "what `ros2 run` starts"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    for args in (("topic", "list"), ("run", "demo", "env"), ("bag", "record", "-a")):
        result = ros2(*args, env=env)
        assert result.returncode == 1 and "qdp only runs DDS on localhost" in result.stderr, (args, result)
        assert result.stdout == ""


def test_pkg_list_and_executables(prefixes: dict[str, str]) -> None:
    assert ros2("pkg", "list", env=prefixes).stdout == "demo\nother\n"
    assert ros2("pkg", "executables", "demo", env=prefixes).stdout == "demo dup\ndemo hello\ndemo tools/dup\n"
    assert ros2("pkg", "executables", env=prefixes).stdout.splitlines()[-1] == "other tool"
    missing = ros2("pkg", "executables", "nopkg", env=prefixes)
    assert missing.returncode == 1 and missing.stderr.strip() == "Package 'nopkg' not found"


def test_the_venv_install_runs_qdps_executables() -> None:
    env = dict(os.environ)
    env.pop("AMENT_PREFIX_PATH", None)  # nothing sourced: the venv is the prefix
    assert "qdp_policy policy_node" in ros2("pkg", "executables", "qdp_policy", env=env).stdout
    result = ros2("run", "qdp_bringup", "qdp_bag_repair", "--help", env=env)
    assert result.returncode == 0 and "usage: qdp_bag_repair" in result.stdout


def test_help_says_what_it_is_and_names_the_real_ros2cli() -> None:
    text = ros2("--help").stdout
    assert "qdp's `ros2`" in text and "pip install" in text and "real ros2cli" in text and "QDP_ROS2CLI=1" in text


def test_a_real_ros2_on_path_is_run_instead(tmp_path: Path) -> None:
    fake = tmp_path / "opt_ros" / "bin" / "ros2"
    fake.parent.mkdir(parents=True)
    fake.write_text('#!/bin/sh\necho "real ros2 $*"\n')
    fake.chmod(0o755)
    env = dict(os.environ)
    env.pop("QDP_ROS2CLI", None)
    env["PATH"] = os.pathsep.join([str(VENV_BIN), str(fake.parent), env.get("PATH", "")])
    result = subprocess.run([ROS2, "topic", "list"], capture_output=True, text=True, env=env, timeout=60)
    assert result.stdout == "real ros2 topic list\n" and "a real ros2cli is installed" in result.stderr
    env["QDP_ROS2CLI"] = "1"
    ours = subprocess.run([ROS2, "pkg", "list"], capture_output=True, text=True, env=env, timeout=60)
    assert "qdp_policy" in ours.stdout.split()


# --- YAML -> message and message -> YAML --------------------------------------------------------------

def _now():
    from builtin_interfaces.msg import Time

    return Time(sec=12, nanosec=34)


def test_filling_nested_fields_arrays_defaults_and_stamps() -> None:
    from qdp_ros2cli.core.fields import interface_class, parse_yaml, set_fields

    goal = interface_class("qdp_interfaces/msg/PrimitiveGoal")()
    set_fields(goal, parse_yaml("{header: auto, goal_id: g1, pick_world: {x: 0.5, y: -0.1}, place_world: {}, "
                                "pick_u: 3, lift_height_m: 1, image_stamp: now}"), _now)
    assert (goal.header.stamp.sec, goal.header.stamp.nanosec, goal.header.frame_id) == (12, 34, "")
    assert (goal.pick_world.x, goal.pick_world.y, goal.pick_world.z) == (0.5, -0.1, 0.0)
    assert goal.lift_height_m == 1.0 and isinstance(goal.lift_height_m, float) and goal.image_stamp.sec == 12
    info = interface_class("sensor_msgs/msg/CameraInfo")()
    set_fields(info, parse_yaml("{k: [1, 0, 2, 0, 1, 3, 0, 0, 1], d: [0.5], header: {frame_id: cam, stamp: now}}"),
               _now)
    assert list(info.k) == [1.0, 0.0, 2.0, 0.0, 1.0, 3.0, 0.0, 0.0, 1.0] and list(info.d) == [0.5]
    assert info.header.frame_id == "cam" and info.header.stamp.nanosec == 34
    poses = interface_class("geometry_msgs/PoseArray")()  # pkg/Name means pkg/msg/Name
    set_fields(poses, parse_yaml("{poses: [{position: {x: 1}}, {}]}"), _now)
    assert [p.position.x for p in poses.poses] == [1.0, 0.0]


@pytest.mark.parametrize(("type_name", "text", "message"), [
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick: {x: 1}}", "has no field 'pick' (its fields: header, goal_id"),
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick_world: {w: 1}}", "has no field 'pick_world.w'"),
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick_world: {x: abc}}", "Field 'pick_world.x' (double): 'abc' is a str"),
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick_u: 1.5}",
     "Field 'pick_u' (int32): 1.5 is a float, expected an integer"),
    ("qdp_interfaces/msg/PrimitiveStatus", "{state: 300}", "Field 'state' (uint8): 300 is out of range [0, 255]"),
    ("qdp_interfaces/msg/PrimitiveStatus", "{grasp_success: 'false'}", "expected a boolean"),
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick_world: 3}", "Field 'pick_world' (geometry_msgs/msg/Point): 3 is a int"),
    ("sensor_msgs/msg/CameraInfo", "{k: [1, 2]}", "Field 'k': 2 elements, expected exactly 9"),
    ("sensor_msgs/msg/CameraInfo", "{d: 1.0}", "Field 'd': 1.0 is a float, expected a list"),
    ("qdp_interfaces/msg/PrimitiveGoal", "{pick_world: {x: 1}", "is not valid YAML"),
    ("qdp_interfaces/msg/PrimitiveGoal", "[1, 2]", "needs to be a dictionary in YAML format"),
    ("qdp_interfaces/msg/Nope", "{}",
     "'qdp_interfaces/msg' has no 'Nope' (known: ClothCoverage, EpisodeState, PolicyEpisodeEnd"),
    ("nopkg/msg/X", "{}", "no Python package 'nopkg.msg' is installed"),
    ("PrimitiveGoal", "{}", "expected 'package/msg/Name'"),
])
def test_bad_values_name_the_field_and_what_is_allowed(type_name: str, text: str, message: str) -> None:
    from qdp_ros2cli.core.ament import CliError
    from qdp_ros2cli.core.fields import interface_class, parse_yaml, set_fields

    with pytest.raises(CliError) as err:
        set_fields(interface_class(type_name)(), parse_yaml(text), _now)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_echo_yaml_is_ros2clis() -> None:
    from sensor_msgs.msg import CameraInfo

    from qdp_ros2cli.core.fields import to_yaml

    info = CameraInfo(width=4, d=[0.1, 0.2], distortion_model="plumb_bob")
    text = to_yaml(info, truncate_length=2)
    assert text.startswith("header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: ''\nheight: 0\nwidth: 4\n")
    assert "d:\n- 0.1\n- 0.2\nk:\n- 0.0\n- 0.0\n- '...'\n" in text and text.endswith("  do_rectify: false\n")
    short = to_yaml(info, no_arr=True)
    assert "d: '<sequence type: double, length: 2>'\nk: '<array type: double[9]>'\n" in short
    assert "p: '<array type: double[12]>'\n" in short


def test_interface_show_expands_nested_types() -> None:
    result = ros2("interface", "show", "qdp_interfaces/action/ExecutePrimitive")
    lines = result.stdout.splitlines()
    assert result.returncode == 0 and lines[0].startswith("# Run one cloth primitive")
    i = lines.index("PrimitiveGoal goal")
    assert lines[i + 1:i + 4] == ["\tstd_msgs/Header header", "\t\tbuiltin_interfaces/Time stamp", "\t\t\tint32 sec"]
    assert lines.count("---") == 2 and "\tuint8 ACCEPTED=0" in lines and "float32 progress" in lines
    plain = ros2("interface", "show", "geometry_msgs/msg/PoseStamped", "--no-comments").stdout.splitlines()
    assert plain[0] == "std_msgs/Header header" and "\t\tfloat64 w 1" in plain


def test_interface_list_has_qdps_types() -> None:
    text = ros2("interface", "list").stdout
    assert "Messages:\n" in text and "    qdp_interfaces/msg/PrimitiveGoal\n" in text
    assert "Services:\n" in text and "    qdp_interfaces/srv/ResetEpisode\n" in text
    assert text.endswith("Actions:\n    qdp_interfaces/action/ExecutePrimitive\n") or \
        "    qdp_interfaces/action/ExecutePrimitive\n" in text.split("Actions:")[1]


def test_franka_grippers_actions_show_as_franka_ros2_defines_them() -> None:
    text = ros2("interface", "list").stdout
    actions = text.split("Actions:")[1]
    assert all(f"    franka_msgs/action/{name}\n" in actions for name in ("Grasp", "Move", "Homing"))
    lines = ros2("interface", "show", "franka_msgs/action/Grasp", "--no-comments").stdout.splitlines()
    assert lines == ["float64 width", "GraspEpsilon epsilon", "\tfloat64 inner 0.005", "\tfloat64 outer 0.005",
                     "float64 speed", "float64 force", "---", "bool success", "string error", "---",
                     "float64 current_width"]


def test_a_closed_pipe_ends_quietly_with_sigpipes_code() -> None:
    """`ros2 interface list | head -1`: once the reader is gone, no traceback, exit code 128 + SIGPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write
    try:
        result = subprocess.run([ROS2, "interface", "list"], stdout=write_end, stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, QDP_ROS2CLI="1"), timeout=60)
    finally:
        os.close(write_end)
    assert (result.returncode, result.stderr) == (128 + signal.SIGPIPE, "")


@pytest.mark.parametrize(("name", "message"), [
    ("qdp_interfaces/msg/Nope",
     "package 'qdp_interfaces' has no msg 'Nope' (its msg types: ClothCoverage, EpisodeState"),
    ("nopkg/msg/X", "Unknown package 'nopkg'"),
    ("qdp_interfaces/Nope", "expected 'package/msg/srv/action/Name'"),
])
def test_interface_show_bad_names(name: str, message: str) -> None:
    result = ros2("interface", "show", name)
    assert result.returncode == 1 and message in result.stderr and result.stdout == ""


# --- ros2 bag info ------------------------------------------------------------------------------------

def _local(ns: int) -> str:
    seconds, ms = divmod(ns // 1_000_000, 1000)
    t = time.localtime(seconds)
    return f"{time.strftime('%b %e %Y %H:%M:%S', t)}.{ms} ({seconds}.{ms})"


def _rosbags_bag(path: Path) -> None:
    """A bag written by the rosbags library directly (sqlite3), as any rosbags user would."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        empty = writer.add_connection("/empty", "std_msgs/msg/String", typestore=store)
        del empty
        for i, stamp in enumerate((1_700_000_000_005_000_000, 1_700_000_001_250_000_000, 1_700_000_012_999_000_000)):
            writer.write(chatter, stamp, store.serialize_cdr(String(data=f"m{i}"), "std_msgs/msg/String"))


def test_bag_info_of_a_rosbags_bag_is_rosbag2s_layout(tmp_path: Path) -> None:
    bag = tmp_path / "chatter_bag"
    _rosbags_bag(bag)
    size = (bag / "chatter_bag.db3").stat().st_size
    start, end = 1_700_000_000_005_000_000, 1_700_000_012_999_000_000
    expected = textwrap.dedent(f"""
        Files:             chatter_bag.db3
        Bag size:          {size / 1024:.1f} KiB
        Storage id:        sqlite3
        ROS Distro:        rosbags
        Duration:          12.994s
        Start:             {_local(start)}
        End:               {_local(end)}
        Messages:          3
        Topic information: Topic: /chatter | Type: std_msgs/msg/String | Count: 3 | Serialization Format: cdr
                           Topic: /empty | Type: std_msgs/msg/String | Count: 0 | Serialization Format: cdr
        Service:           0
        Service information: 
        """)  # noqa: W291 - rosbag2 ends that label with a space
    result = ros2("bag", "info", str(bag))
    assert result.returncode == 0 and result.stdout == expected, result.stdout
    assert _local(start).endswith(".5 (1700000000.5)"), "rosbag2 prints the milliseconds without leading zeros"


def test_bag_info_of_a_qdp_bag_says_jazzy(tmp_path: Path) -> None:
    from qdp_bringup.core.bag import BagWriter

    writer = BagWriter(tmp_path / "bag")
    cdr = b"\x00\x01\x00\x00" + b"\0" * 60  # a little-endian CDR PrimitiveStatus of zeros
    writer.write("/primitive_status", "qdp_interfaces/msg/PrimitiveStatus", 2_000_000_000, cdr)
    writer.close()
    text = ros2("bag", "info", str(tmp_path / "bag")).stdout
    assert "\nROS Distro:        jazzy\n" in text and "Storage id:        mcap\n" in text
    assert "Topic information: Topic: /primitive_status | Type: qdp_interfaces/msg/PrimitiveStatus | Count: 1 |" in text
    assert "Duration:          0.0s\n" in text and "Files:             bag.mcap\n" in text


@pytest.mark.parametrize("case", ["missing", "empty_dir", "bad_yaml"])
def test_bag_info_and_play_of_a_directory_that_is_not_a_bag(tmp_path: Path, case: str) -> None:
    path = tmp_path / "x"
    if case != "missing":
        path.mkdir()
    if case == "bad_yaml":
        (path / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    for verb in ("info", "play"):
        result = ros2("bag", verb, str(path))
        assert result.returncode == 1 and result.stdout == "" and str(path) in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
        assert ("is not a rosbag2 bag" if case != "bad_yaml" else "is not rosbag2 metadata") in result.stderr


def test_bag_sizes_are_formatted_as_rosbag2s() -> None:
    from qdp_ros2cli.core.baginfo import format_duration, format_size

    assert [format_size(n) for n in (0, 1023, 1024, 1536 * 1024, 5 * 1024**3)] == \
        ["0 B", "1023 B", "1.0 KiB", "1.5 MiB", "5.0 GiB"]
    assert format_duration(61_042_000_000) == "61.42", "milliseconds without their leading zero, as rosbag2"
