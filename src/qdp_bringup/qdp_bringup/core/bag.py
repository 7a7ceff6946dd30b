"""rosbag2 bags of the graph, written and read with `rosbags` (no rosbag2 here), and their repair.

Writing (`BagWriter`): raw CDR bytes as they came off DDS, MCAP by default (sqlite3 optional), with the
message definitions (our own types registered from qdp_interfaces' .msg files). Durability: rosbags' MCAP
writer keeps the newest chunk (up to 1 MiB) in memory and writes the summary, footer and metadata.yaml
only on close, so a killed writer would leave an unreadable file. `checkpoint()` (the recorder calls it
every second) writes the pending chunk out and fsyncs it, and sqlite3 commits; after a SIGKILL the
file holds every message up to the last checkpoint, and `repair(path)` (`qdp_bag_repair PATH`, in the
spirit of `ros2 bag reindex`) rewrites it into a complete bag that every reader opens.

Reading: `open_reader(paths)` is rosbags' AnyReader with our types registered; the MCAP file is also a
plain MCAP file for the `mcap` + `mcap-ros2-support` readers (docs/architecture.md shows both).
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Literal

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from qdp_common import cli
from qdp_common.paths import repo_root

Storage = Literal["mcap", "sqlite3"]
INTERFACES_PACKAGE = "qdp_interfaces"
ROS_DISTRO = "jazzy"
"""What metadata.yaml's ros_distro says for qdp's bags (rosbags writes its own name there)."""


MAGIC: dict[Storage, bytes] = {"mcap": b"\x89MCAP0\r\n", "sqlite3": b"SQLite format 3\x00"}
"""How each storage file begins."""


class BagError(RuntimeError):
    """A bag that cannot be written, read or repaired; the message says which and why."""


def interface_dir() -> Path:
    """Directory of qdp_interfaces' .msg files: installed share/ (sys.prefix, AMENT_PREFIX_PATH) or the checkout."""
    prefixes = [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]
    candidates = [Path(p) / "share" / INTERFACES_PACKAGE for p in prefixes if p]
    root = repo_root()
    if root is not None:
        candidates.append(root / "src" / INTERFACES_PACKAGE)
    for candidate in candidates:
        if (candidate / "msg").is_dir():
            return candidate
    raise BagError(f"{INTERFACES_PACKAGE} message files not found in {[str(c) for c in candidates]}")


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """ROS 2 Jazzy's types plus qdp_interfaces' messages (registered from their .msg files)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted((interface_dir() / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


class BagWriter:
    """A rosbag2 bag being recorded: connections added on first use, raw CDR messages, checkpoints."""

    def __init__(self, path: Path, storage: Storage = "mcap") -> None:
        if path.exists():
            raise BagError(f"bag {path} exists already; choose a new path (bags are never overwritten)")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.storage = storage
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(path, version=9, storage_plugin=plugin)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self._qos: dict[str, list[Qos]] = {}
        self.count = 0

    def offer_qos(self, topic: str, profiles: list[Qos]) -> None:
        """The QoS profiles `topic` was published with, stored in metadata.yaml when its first message comes."""
        self._qos[topic] = list(profiles)

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register `topic` now (a topic without messages is still listed, as rosbag2 lists it)."""
        if topic not in self._connections:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=self._qos.get(topic, ()))

    def write(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        """Append one serialised message (CDR bytes) of `msgtype` on `topic` at `stamp_ns`."""
        self.add_topic(topic, msgtype)
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.count += 1

    def checkpoint(self) -> None:
        """Put everything written so far on disk, so that a killed recorder loses nothing before this call."""
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == "mcap":
            if storage.chunk.bio.tell():  # rosbags' McapWriter: close the pending chunk into the file
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()

    def close(self) -> None:
        """Write the index, summary and metadata.yaml (ros_distro: jazzy): a complete bag."""
        if self._writer.storage is not None:
            self._writer.close()
            _set_ros_distro(self.path)


def _set_ros_distro(path: Path) -> None:
    meta = path / "metadata.yaml"
    text = meta.read_text()
    meta.write_text(text.replace("ros_distro: rosbags", f"ros_distro: {ROS_DISTRO}", 1))


def is_complete(path: Path) -> bool:
    """True if the bag was closed properly (metadata.yaml written)."""
    return (path / "metadata.yaml").is_file()


def open_reader(paths: list[Path]) -> AnyReader:
    """rosbags' AnyReader over `paths` with qdp's types; use as a context manager."""
    for path in paths:
        if not is_complete(path):
            raise BagError(f"bag {path} has no metadata.yaml: its recorder did not close it (killed?); "
                           f"run `qdp_bag_repair {path}` first")
    return AnyReader(list(paths), default_typestore=typestore())


@dataclass(frozen=True)
class RepairResult:
    """What `repair` recovered."""

    path: Path
    messages: int
    topics: int
    kept_original: Path


def _mcap_records(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log time [ns], CDR bytes) of every message in complete chunks of an MCAP file."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with path.open("rb") as fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas[record.schema_id])
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, msgtype = channels[record.channel_id]
                    yield topic, msgtype, record.log_time, bytes(record.data)
        except (McapError, EOFError, ValueError, KeyError, OSError):
            return  # the end of what was written before the writer died


def _sqlite_records(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, timestamp [ns], CDR bytes) of every committed message of a rosbag2 sqlite3 file."""
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        topics = {tid: (name, typ) for tid, name, typ in conn.execute("SELECT id, name, type FROM topics")}
        for tid, stamp, data in conn.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
            yield (*topics[tid], int(stamp), bytes(data))
    finally:
        conn.close()


def _storage_file(path: Path) -> tuple[Path, Storage]:
    """The bag's one .mcap or .db3 file and its storage; BagError if there is not exactly one or it is corrupt."""
    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3"))
    if len(files) != 1:
        raise BagError(f"bag {path}: expected one .mcap or .db3 file, found {[f.name for f in files]}")
    source = files[0]
    storage: Storage = "mcap" if source.suffix == ".mcap" else "sqlite3"
    with source.open("rb") as fh:
        if fh.read(len(MAGIC[storage])) != MAGIC[storage]:
            raise BagError(f"bag {path}: {source.name} is not an {storage} file (it does not begin with "
                           f"{MAGIC[storage]!r}); nothing can be recovered from it")
    return source, storage


def repair(path: Path) -> RepairResult:
    """Rewrite a bag whose recorder was killed (no metadata.yaml) into a complete one at the same path.

    The original directory is kept beside it as `<path>.killed`. Messages in the file's complete MCAP chunks
    (or committed sqlite3 transactions), i.e. everything up to the recorder's last checkpoint, are kept.
    """
    path = Path(path)
    if is_complete(path):
        raise BagError(f"bag {path} is complete (it has metadata.yaml); nothing to repair")
    source, storage = _storage_file(path)
    records = _mcap_records(source) if storage == "mcap" else _sqlite_records(source)
    tmp = path.with_name(path.name + ".repairing")
    if tmp.exists():
        shutil.rmtree(tmp)
    writer = BagWriter(tmp, storage)
    topics: set[str] = set()
    try:
        for topic, msgtype, stamp, data in records:
            writer.write(topic, msgtype, stamp, data)
            topics.add(topic)
        writer.close()
    except BaseException:  # nothing half-written stays beside the bag (Ctrl-C included)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    kept = path.with_name(path.name + ".killed")
    if kept.exists():
        shutil.rmtree(kept)
    path.rename(kept)
    tmp.rename(path)
    for stale in path.glob("*"):  # the new file is named after the temporary directory: rename it
        if stale.stem == tmp.name:
            stale.rename(path / f"{path.name}{stale.suffix}")
    _rename_in_metadata(path, tmp.name, path.name)
    return RepairResult(path, writer.count, len(topics), kept)


def _rename_in_metadata(path: Path, old: str, new: str) -> None:
    meta = path / "metadata.yaml"
    meta.write_text(meta.read_text().replace(old, new))


def bag_dir(text: str) -> Path:
    """argparse type of a bag argument: an existing directory holding metadata.yaml or one .mcap / .db3 file."""
    path = cli.existing_dir(text)
    if not is_complete(path) and not (list(path.glob("*.mcap")) or list(path.glob("*.db3"))):
        raise cli.Refused(text, "a rosbag2 bag directory (metadata.yaml, .mcap or .db3)", "it holds no bag files")
    return path


def killed_bag_dir(text: str) -> Path:
    """argparse type of qdp_bag_repair's argument: the bag of a killed recorder whose file can be read, in a
    directory where the repaired bag can be written."""
    path = bag_dir(text)
    if is_complete(path):
        raise cli.Refused(text, "the bag of a killed recorder (no metadata.yaml)", "it is complete; nothing to repair")
    problem = cli.writable_dir_problem(path.parent)
    if problem:
        raise cli.Refused(text, "a bag in a writable directory (the repaired bag is written beside it)", problem)
    try:
        _storage_file(path)
    except BagError as exc:
        raise cli.Refused(text, "a killed recorder's bag with one readable .mcap or .db3 file", str(exc)) from exc
    return path


@cli.entry_point("qdp_bag_repair")
def main(argv: list[str] | None = None) -> int:
    """`qdp_bag_repair BAG...`: make bags of killed recorders readable again."""
    parser = cli.ArgumentParser(prog="qdp_bag_repair",
                                description="Rewrite rosbag2 bags whose recorder was killed into complete bags.")
    parser.add_argument("bags", nargs="+", metavar="BAG")
    args = parser.parse_args(argv)
    bags = [cli.apply("BAG", killed_bag_dir, text) for text in args.bags]  # after parsing: flags first
    if cli.check_only():
        return cli.checked("qdp_bag_repair")
    for bag in bags:
        try:
            result = repair(bag)
        except BagError as exc:
            raise cli.RunError(str(exc)) from exc
        print(f"[qdp_bag_repair] {result.path}: {result.messages} messages on {result.topics} topics recovered "
              f"(original kept as {result.kept_original})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
