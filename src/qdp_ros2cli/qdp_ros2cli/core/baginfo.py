"""`ros2 bag info DIR`: the summary rosbag2 prints (rosbag2_py's format_bag_metadata), from metadata.yaml.

Same fields in the same order and widths: times in local time as `%b %e %Y %H:%M:%S.<ms>` with the seconds
since the epoch in brackets (rosbag2 prints the milliseconds without leading zeros: 12.5 is 12 s 5 ms), sizes
in B / KiB / MiB / GiB / TiB with one decimal, `ros_distro` "unknown" when the bag names none.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from qdp_ros2cli.core.ament import CliError

INDENT = " " * 19
"""rosbag2 aligns every value after the longest label ("Topic information: ")."""


@dataclass(frozen=True)
class TopicCount:
    name: str
    type: str
    count: int
    serialization_format: str
    offered_qos_profiles: object


@dataclass(frozen=True)
class BagMetadata:
    """What metadata.yaml says (rosbag2 version 4 to 9), with the bag's size on disk."""

    path: Path
    storage_identifier: str
    ros_distro: str
    relative_file_paths: list[str]
    bag_size: int
    starting_time_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicCount]


def read_metadata(path: Path) -> BagMetadata:
    """metadata.yaml of the bag directory `path`; CliError if `path` is not a rosbag2 bag."""
    path = Path(path)
    meta = path / "metadata.yaml"
    if not path.is_dir() or not meta.is_file():
        why = "no such directory" if not path.is_dir() else "no metadata.yaml"
        raise CliError(f"'{path}' is not a rosbag2 bag: {why} "
                       f"(a bag is a directory with metadata.yaml and its .mcap or .db3 files)")
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        topics = [TopicCount(t["topic_metadata"]["name"], t["topic_metadata"]["type"], int(t["message_count"]),
                             t["topic_metadata"].get("serialization_format", "cdr"),
                             t["topic_metadata"].get("offered_qos_profiles", ""))
                  for t in info.get("topics_with_message_count") or []]
        files = list(info.get("relative_file_paths") or [])
        return BagMetadata(path, info["storage_identifier"], str(info.get("ros_distro") or "unknown"), files,
                           sum((path / f).stat().st_size for f in files if (path / f).is_file()),
                           int(info["starting_time"]["nanoseconds_since_epoch"]), int(info["duration"]["nanoseconds"]),
                           int(info["message_count"]), topics)
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise CliError(f"'{meta}' is not rosbag2 metadata ({type(exc).__name__}: {exc}); expected the "
                       f"rosbag2_bagfile_information mapping rosbag2 writes") from None


def _seconds_ms(ns: int) -> tuple[int, str]:
    ms = ns // 1_000_000
    return ms // 1000, str(ms % 1000)


def format_duration(ns: int) -> str:
    seconds, frac = _seconds_ms(ns)
    return f"{seconds}.{frac}"


def format_time_point(ns: int) -> str:
    seconds, frac = _seconds_ms(ns)
    local = time.localtime(seconds)
    return f"{time.strftime('%b %e %Y', local)} {time.strftime('%H:%M:%S', local)}.{frac} ({seconds}.{frac})"


def format_size(size_bytes: int) -> str:
    size, index = float(size_bytes), 0
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    while size >= 1024 and index < 4:
        size /= 1024
        index += 1
    return f"{size:.{0 if index == 0 else 1}f} {units[index]}"


def _rows(items: list[str]) -> str:
    return ("\n" + INDENT).join(items) + "\n" if items else "\n"


def format_bag_info(meta: BagMetadata) -> str:
    """The text `ros2 bag info` prints, starting with its empty line."""
    topics = [f"Topic: {t.name} | Type: {t.type} | Count: {t.count} | Serialization Format: {t.serialization_format}"
              for t in meta.topics]
    return ("\n"
            f"Files:             {_rows(meta.relative_file_paths)}"
            f"Bag size:          {format_size(meta.bag_size)}\n"
            f"Storage id:        {meta.storage_identifier}\n"
            f"ROS Distro:        {meta.ros_distro}\n"
            f"Duration:          {format_duration(meta.duration_ns)}s\n"
            f"Start:             {format_time_point(meta.starting_time_ns)}\n"
            f"End:               {format_time_point(meta.starting_time_ns + meta.duration_ns)}\n"
            f"Messages:          {meta.message_count}\n"
            f"Topic information: {_rows(topics)}"
            "Service:           0\n"
            "Service information: \n")
