"""qdp_bag_report: a recorded run as a picture and a table.

    qdp_bag_report BAG [--out report.png]

Per goal of the bag (primitive_goal), in order: the colour image it was decided on (the recorded frame with
the goal's image stamp, else the last one before the goal) and the first frame after its final status,
with the pick (circle) and place (cross) drawn and an arrow between them; above them, coverage per step
(the statuses' coverage before / after, and the sim's ground-truth coverage over time), and why the episode
ended (policy_node's `policy/episode_end`: the budget, the target coverage, or no move expected to help). Prints
one line per step and the end. A bag whose recorder was killed is repaired first (a copy is kept, see
qdp_bringup.core.bag).
"""

from __future__ import annotations

import bisect
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from qdp_bringup.core.bag import BagError, bag_dir, is_complete, killed_bag_dir, open_reader, repair
from qdp_common import cli

TILE_W = 480
PLOT_H = 260
STATE_NAMES = {0: "ACCEPTED", 1: "REJECTED", 2: "RUNNING", 3: "SUCCEEDED", 4: "FAILED"}


@dataclass
class Step:
    """One goal of the run and what became of it."""

    goal: object
    final: object | None = None
    before: tuple[int, np.ndarray] | None = None
    after: tuple[int, np.ndarray] | None = None


@dataclass
class Run:
    """What the report needs from a bag."""

    steps: list[Step] = field(default_factory=list)
    frames: list[tuple[int, np.ndarray]] = field(default_factory=list)
    """(stamp [ns], (H, W, 3) uint8 RGB) of every recorded colour image, in time order."""
    coverage: list[tuple[int, float]] = field(default_factory=list)
    full_width_px: int = 0
    """Width of the recorded images' camera_info."""
    k: np.ndarray | None = None
    """(3, 3) K of the recorded images (camera_info: scaled with the images when the recorder strides them)."""
    T_world_cam: np.ndarray | None = None
    """(4, 4) pose of the camera's optical frame (camera_pose), if recorded."""
    end: object | None = None
    """policy_node's PolicyEpisodeEnd (why the episode ended), if recorded."""


def _ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _rgb(img: object) -> np.ndarray:
    channels = 4 if img.encoding in ("bgra8", "rgba8") else 3
    arr = np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.step)[:, : img.width * channels]
    arr = arr.reshape(img.height, img.width, channels)
    return np.ascontiguousarray(arr[..., [2, 1, 0]] if img.encoding.startswith("bgr") else arr[..., :3])


def read_run(bag: Path) -> Run:
    """Goals, statuses, colour frames and coverage of a bag."""
    run = Run()
    goals: dict[str, Step] = {}
    with open_reader([bag]) as reader:
        for connection, _t, raw in reader.messages():
            topic = connection.topic
            kind = next((k for k in ("primitive_goal", "primitive_status", "rgb/image_raw", "rgb/camera_info",
                                     "episode", "camera_pose", "policy/episode_end")
                         if topic == f"/{k}" or topic.endswith(f"/{k}")), None)
            if kind is None:
                continue
            msg = reader.deserialize(raw, connection.msgtype)
            if kind == "primitive_goal":
                goals[msg.goal_id] = Step(msg)
                run.steps.append(goals[msg.goal_id])
            elif kind == "primitive_status":
                if msg.goal_id in goals and msg.state in (1, 3, 4):
                    goals[msg.goal_id].final = goals[msg.goal_id].final or msg
            elif kind == "rgb/image_raw":
                run.frames.append((_ns(msg.header.stamp), _rgb(msg)))
            elif kind == "episode":
                run.coverage.append((_ns(msg.header.stamp), float(msg.coverage)))
            elif kind == "camera_pose":
                run.T_world_cam = _pose_matrix(msg.pose)
            elif kind == "policy/episode_end":
                run.end = msg
            else:
                run.full_width_px = int(msg.width)
                run.k = np.asarray(msg.k, float).reshape(3, 3)
    run.frames.sort(key=lambda f: f[0])
    stamps = [f[0] for f in run.frames]
    for step in run.steps:
        image_ns = _ns(step.goal.image_stamp) or _ns(step.goal.header.stamp)
        i = bisect.bisect_right(stamps, image_ns) - 1
        step.before = run.frames[i] if i >= 0 else None
        if step.final is not None:
            j = bisect.bisect_left(stamps, _ns(step.final.header.stamp))
            step.after = run.frames[j] if j < len(run.frames) else None
    return run


def _pose_matrix(pose: object) -> np.ndarray:
    """(4, 4) transform of a geometry_msgs/Pose (unit quaternion xyzw)."""
    q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w], float)
    x, y, z, w = q / np.linalg.norm(q)
    T = np.eye(4)
    T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


def _goal_pixels(step: Step, run: Run, frame_width: int) -> list[tuple[int, int]] | None:
    """Tile pixels of the goal's pick and place: its world points projected with the recorded camera_info and
    camera_pose (right whatever the recorder's image stride), else its pixel coordinates (full-size image)."""
    g = step.goal
    px = TILE_W / frame_width
    if run.k is not None and run.T_world_cam is not None:
        T_cam_world = np.linalg.inv(run.T_world_cam)
        points = []
        for p in (g.pick_world, g.place_world):
            cam = T_cam_world[:3, :3] @ np.array([p.x, p.y, p.z]) + T_cam_world[:3, 3]
            u, v, w = run.k @ cam
            points.append((round(u / w * px), round(v / w * px)))
        return points
    if g.pick_u < 0 or g.place_u < 0:
        return None
    px = TILE_W / (run.full_width_px or frame_width)  # goal pixels are in the camera's full-size image
    return [(round((g.pick_u + 0.5) * px), round((g.pick_v + 0.5) * px)),
            (round((g.place_u + 0.5) * px), round((g.place_v + 0.5) * px))]


def _label(img: np.ndarray, text: str) -> None:
    """`text` in the top-left corner of `img`, white on a black box (legible on any frame)."""
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.6
    (w, h), baseline = cv2.getTextSize(text, font, scale, 1)
    cv2.rectangle(img, (0, 0), (w + 12, h + baseline + 10), (0, 0, 0), -1)
    cv2.putText(img, text, (6, h + 5), font, scale, (255, 255, 255), 1)


def _tile(frame: tuple[int, np.ndarray] | None, step: Step, run: Run, label: str) -> np.ndarray:
    if frame is None:
        tile = np.full((TILE_W * 9 // 16, TILE_W, 3), 40, np.uint8)
        _label(tile, f"{label}: no frame recorded")
        return tile
    img = cv2.cvtColor(frame[1], cv2.COLOR_RGB2BGR)
    scale = TILE_W / img.shape[1]
    img = cv2.resize(img, (TILE_W, round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    pixels = _goal_pixels(step, run, frame[1].shape[1])
    if pixels is not None:
        pick, place = pixels
        cv2.arrowedLine(img, pick, place, (255, 255, 255), 2, tipLength=0.08)
        cv2.circle(img, pick, 9, (0, 0, 255), 2)
        cv2.drawMarker(img, place, (0, 255, 0), cv2.MARKER_CROSS, 18, 2)
    _label(img, f"{label} t={frame[0] / 1e9:.1f}s")
    return img


def _plot(run: Run, width: int) -> np.ndarray:
    plot = np.full((PLOT_H, width, 3), 255, np.uint8)
    pad = 50
    xs = list(range(len(run.steps) + 1))
    values = [_first_coverage(run)] + [s.final.coverage_after if s.final else math.nan for s in run.steps]

    def to_px(i: float, c: float) -> tuple[int, int]:
        x = pad + (width - 2 * pad) * i / max(1, len(xs) - 1)
        return round(x), round(PLOT_H - pad - (PLOT_H - 2 * pad) * min(max(c, 0.0), 1.0))

    for level in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = to_px(0, level)[1]
        cv2.line(plot, (pad, y), (width - pad, y), (220, 220, 220), 1)
        cv2.putText(plot, f"{level:.2f}", (5, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    points = [to_px(i, c) for i, c in zip(xs, values) if not math.isnan(c)]
    for a, b in zip(points, points[1:]):
        cv2.line(plot, a, b, (200, 80, 0), 2)
    for (i, c), p in zip([(i, c) for i, c in zip(xs, values) if not math.isnan(c)], points):
        cv2.circle(plot, p, 4, (200, 80, 0), -1)
        cv2.putText(plot, f"{c:.2f}", (p[0] - 14, p[1] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.putText(plot, str(i), (p[0] - 4, PLOT_H - pad + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(plot, "coverage per step (step 0: crumpled start)", (pad, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (0, 0, 0), 1)
    if run.end is not None:
        cv2.putText(plot, end_line(run)[:110], (pad, 45), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 120), 1)
    return plot


def end_line(run: Run) -> str:
    """Why the recorded episode ended, as policy_node said it; a note when the bag does not hold it."""
    if run.end is None:
        return "the bag holds no policy/episode_end: the episode did not end by the policy's rule (stopped early?)"
    return f"ended after {run.end.interactions} interactions: {run.end.detail}"


def _first_coverage(run: Run) -> float:
    if run.steps and run.steps[0].final is not None and not math.isnan(run.steps[0].final.coverage_before):
        return run.steps[0].final.coverage_before
    return run.coverage[0][1] if run.coverage else math.nan


def render_report(run: Run) -> np.ndarray:
    """The report image: the coverage plot above one row per step (before | after)."""
    rows = []
    for k, step in enumerate(run.steps, start=1):
        before = _tile(step.before, step, run, f"{k} before")
        after = _tile(step.after, step, run, f"{k} after")
        h = max(before.shape[0], after.shape[0])
        row = np.full((h + 28, 2 * TILE_W, 3), 255, np.uint8)
        row[28:28 + before.shape[0], :TILE_W] = before
        row[28:28 + after.shape[0], TILE_W:] = after
        cv2.putText(row, _caption(k, step), (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        rows.append(row)
    return np.vstack([_plot(run, 2 * TILE_W), *rows]) if rows else _plot(run, 2 * TILE_W)


def _caption(k: int, step: Step) -> str:
    g, f = step.goal, step.final
    params = {"pick_and_place": f"h={g.lift_height_m:g} m t={g.duration_s:g} s", "drag": f"t={g.duration_s:g} s",
              "dynamic": f"v={g.mid_speed_mps:g} m/s"}.get(g.primitive, "")
    reason = f" ({f.reason[:60]})" if f is not None and f.reason else ""
    outcome = "no final status" if f is None else (
        f"{STATE_NAMES[f.state]} {f.coverage_before:.3f} -> {f.coverage_after:.3f}{reason}")
    return f"{k}. {g.goal_id}: {g.primitive} {params}; {outcome}"


def _png(text: str) -> Path:
    """argparse type of `--out`: a .png file path in a directory that can be created and written."""
    path = cli.output_file(text)
    if path.suffix.lower() != ".png":
        raise cli.Refused(text, "a .png file path")
    return path


def _read(bag: Path) -> Run:
    """read_run, a bag that rosbags cannot read refused as the argument it is (exit code 2)."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag2 import ReaderError

    try:
        return read_run(bag)
    except (AnyReaderError, ReaderError, BagError, KeyError, ValueError) as exc:
        raise cli.UsageError("BAG", str(bag), "a readable rosbag2 bag", f"{type(exc).__name__}: {exc}") from exc


def _with_steps(run: Run, bag: Path) -> Run:
    """`run`, refused when it holds no goal: a report of 0 steps says nothing."""
    if not run.steps:
        raise cli.UsageError("BAG", str(bag), "a bag of a run with at least one goal (primitive_goal)",
                             f"it holds no goals ({len(run.frames)} colour frames); no report written")
    return run


@cli.entry_point("qdp_bag_report")
def main(argv: list[str] | None = None) -> int:
    """Command line: write the report PNG of a bag and print coverage per step."""
    parser = cli.ArgumentParser(prog="qdp_bag_report", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", metavar="BAG")
    parser.add_argument("--out", type=_png, default=None,
                        help="PNG to write (default: <bag>/../<bag name>_report.png)")
    args = parser.parse_args(argv)
    args.bag = cli.apply("BAG", bag_dir, args.bag)  # after parsing: a wrong flag is reported first
    out = args.out or cli.apply("BAG", _png, str(args.bag.parent / f"{args.bag.name}_report.png"), str(args.bag))
    complete = is_complete(args.bag)
    if complete:
        run = _with_steps(_read(args.bag), args.bag)
    else:
        cli.apply("BAG", killed_bag_dir, str(args.bag))  # it is repaired first: a readable file, a writable place
    if cli.check_only():
        return cli.checked("qdp_bag_report")
    if not complete:
        try:
            result = repair(args.bag)
        except BagError as exc:
            raise cli.RunError(str(exc)) from exc
        print(f"[report] {args.bag} was not closed (killed recorder): repaired, {result.messages} messages kept")
        run = _with_steps(_read(args.bag), args.bag)
    image = render_report(run)
    with cli.staged(out) as partial:
        if not cv2.imwrite(str(partial), image):
            raise cli.RunError(f"--out: OpenCV could not write {out}")
    print(f"[report] step 0: coverage {_first_coverage(run):.3f} (crumpled start)")
    for k, step in enumerate(run.steps, start=1):
        print(f"[report] step {k}: {_caption(k, step)}")
    print(f"[report] {end_line(run)}")
    print(f"[report] {len(run.steps)} steps, {len(run.frames)} colour frames; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
