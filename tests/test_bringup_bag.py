"""Bags written with rosbags: closed bags read back with AnyReader and the mcap reader; a SIGKILLed writer's
bag keeps everything up to its last checkpoint and reads again after qdp_bag_repair."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from qdp_bringup.core.bag import BagError, BagWriter, is_complete, open_reader, repair, typestore

EPISODE = "qdp_interfaces/msg/EpisodeState"

_KILLED_WRITER = r"""
import os, signal, sys
from pathlib import Path
from qdp_bringup.core.bag import BagWriter
sys.path.insert(0, sys.argv[3])
from test_bringup_bag import episode_cdr
writer = BagWriter(Path(sys.argv[1]), sys.argv[2])
for i in range(3000):
    writer.write("episode", "qdp_interfaces/msg/EpisodeState", i * 1000, episode_cdr(i))
    if i == 1999:
        writer.checkpoint()
os.kill(os.getpid(), signal.SIGKILL)
"""


def episode_cdr(i: int) -> bytes:
    """A serialised EpisodeState whose physics_steps is `i`."""
    store = typestore()
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=i, nanosec=0)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="world")
    msg = types[EPISODE](header=header, episode_id="e", seed=1, coverage=0.5, initial_coverage=0.2, cloth_width_m=0.5,
                         cloth_length_m=0.5, physics_steps=i, physics_time_step_s=0.001)
    return store.serialize_cdr(msg, EPISODE)


def _steps(path: Path) -> list[int]:
    with open_reader([path]) as reader:
        return [reader.deserialize(raw, c.msgtype).physics_steps for c, _t, raw in reader.messages()]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_closed_bag_reads_back_with_anyreader(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "bag"
    writer = BagWriter(bag, storage)
    for i in range(50):
        writer.write("episode", EPISODE, i, episode_cdr(i))
    writer.close()
    assert is_complete(bag)
    assert _steps(bag) == list(range(50))


def test_mcap_bag_reads_with_the_independent_mcap_reader(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "bag"
    writer = BagWriter(bag, "mcap")
    for i in range(20):
        writer.write("episode", EPISODE, i, episode_cdr(i))
    writer.close()
    with (bag / "bag.mcap").open("rb") as fh:
        decoded = [(ch.topic, msg.physics_steps) for _s, ch, _m, msg in
                   make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert decoded == [("episode", i) for i in range(20)]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkilled_writer_keeps_what_was_checkpointed(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "bag"
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(bag), storage, str(Path(__file__).parent)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr[-2000:]
    assert not is_complete(bag)
    with pytest.raises(BagError, match="qdp_bag_repair"):
        open_reader([bag])
    result = repair(bag)
    steps = _steps(bag)
    assert steps[:2000] == list(range(2000)), "everything up to the checkpoint survives, in order"
    assert result.messages == len(steps) and result.kept_original.is_dir()
    with pytest.raises(BagError, match="nothing to repair"):
        repair(bag)
