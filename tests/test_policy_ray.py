"""Training on Ray (qdp_policy.tools): the embedded instance stays on loopback, the loop's counters stay right when
a worker's process is killed mid-episode, a worker reports a failed episode and carries on, and a 2-node cluster
in a private network namespace trains with one worker per node through the death of one of them."""

from __future__ import annotations

import ipaddress
import json
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SMALL = ["net.image_side_px=64", "net.channels=[4,8]", "net.stem_stride=2", "net.crop_px=8", "net.crop_channels=[4]",
         "net.theta_hidden=16", "sdqn.batch_size=4", "device=cpu", "warmup_env_steps=4", "updates_per_env_step=1",
         "weight_sync_every_updates=2", "checkpoint_every_env_steps=8"]


def test_the_embedded_ray_refuses_more_workers_than_cores_and_says_what_to_do() -> None:
    import ray

    from qdp_policy.tools.ray_runtime import RayPlacementError, ray_session

    assert not ray.is_initialized()
    with pytest.raises(RayPlacementError, match=r"3 workers need 3 CPUs, this machine's embedded Ray has 2.*"
                                                r"--ray-address"):
        with ray_session(None, workers=3, num_cpus=2):
            pass
    assert not ray.is_initialized()


@pytest.fixture
def embedded_ray():
    """An embedded instance for one test; the loop uses it as it finds it."""
    from qdp_policy.tools.ray_runtime import ray_session

    with ray_session(None, workers=2, num_cpus=2) as mode:
        assert mode == "embedded"
        yield


def _descendants(root: int) -> dict[int, str]:
    """{pid: command line} of `root` and every process below it, from /proc."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = {root}, [root]
    while frontier:
        children = [pid for pid, ppid in parents.items() if ppid in frontier and pid not in found]
        found.update(children)
        frontier = children
    out = {}
    for pid in found:
        try:
            out[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
    return out


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        pass
    return inodes


def _inet_sockets() -> dict[str, tuple[str, str, str]]:
    """{inode: (protocol, local address, remote address)} of this network namespace's TCP and UDP sockets."""
    def address(hex_addr: str) -> str:
        host = hex_addr.split(":")[0]
        raw = bytes.fromhex(host)
        if len(raw) == 4:
            return str(ipaddress.IPv4Address(raw[::-1]))
        words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        return str(ipaddress.IPv6Address(words))

    out = {}
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{proto}").read_text().splitlines()[1:]:
            fields = line.split()
            out[fields[9]] = (proto, address(fields[1]), address(fields[2]))
    return out


def _is_loopback(text: str) -> bool:
    addr = ipaddress.ip_address(text)
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr.is_loopback


def test_every_socket_of_the_embedded_rays_processes_is_on_loopback(embedded_ray) -> None:
    """No socket of the driver, the GCS, the raylet, the dashboard process or a worker listens on or connects
    to a non-loopback address (0.0.0.0 counts as non-loopback: it listens on every interface)."""
    import ray

    @ray.remote(num_cpus=1)
    def pid() -> int:
        return os.getpid()

    worker_pid = ray.get(pid.remote())
    processes = _descendants(os.getpid())
    assert worker_pid in processes
    assert any("gcs_server" in c for c in processes.values()) and any("raylet" in c for c in processes.values())
    table = _inet_sockets()
    seen = []
    for p, command in processes.items():
        for inode in _socket_inodes(p) & table.keys():
            proto, local, remote = table[inode]
            seen.append((p, proto, local, remote))
            assert _is_loopback(local), f"{command[:80]} (pid {p}) has a {proto} socket on {local}"
            if not ipaddress.ip_address(remote).is_unspecified:
                assert _is_loopback(remote), f"{command[:80]} (pid {p}) talks to {remote} over {proto}"
    assert len(seen) >= 4, f"too few sockets found to check: {seen}"


def _fake_config(total: int, workers: int = 2, episode_steps: int = 5):
    from qdp_policy.core.train_config import load_train_config

    return load_train_config(None, [*SMALL, f"total_env_steps={total}", f"workers={workers}",
                                    f"episode_steps={episode_steps}"])


def test_a_worker_sigkilled_mid_episode_is_restarted_its_episode_dropped_and_counted(embedded_ray, tmp_path) -> None:
    """Worker 1 kills its own process at its third interaction (mid-episode; its next call was queued behind it):
    Ray restarts it, the loop counts one restart and one dropped episode (not two: the queued call died with it),
    reseeds it, and the run still collects exactly its steps, all in replay, with no history record from the
    dropped episode."""
    import ray_fakes

    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.tools.loop import run_training

    ray_fakes.ship_by_value()
    marker = tmp_path / "killed"
    killer = type("KillingWorker", (ray_fakes.FakeWorker,), {"kill_marker": str(marker), "step_s": 0.25})
    cfg = _fake_config(total=40)
    seen: list[tuple[int, int]] = []
    result = run_training(cfg, tmp_path / "run", worker_cls=killer,
                          on_result=lambda w, m: seen.append((w, m["pid"])))
    assert marker.exists(), "the worker never killed itself"
    c = result.counters
    assert c.env_steps == 40 and c.worker_restarts == 1 and c.dropped_episodes == 1
    assert c.failed_episodes == 0 and c.worker_errors == 0 and c.updates > 0
    replay = ReplayBuffer(100, 64)
    replay.load(tmp_path / "run" / "replay.npz")
    assert len(replay) == 40
    pids_1 = list(dict.fromkeys(p for w, p in seen if w == 1))
    assert len(pids_1) == 2 and pids_1[0] == int(marker.read_text()), "worker 1 runs in a new process after"
    # worker 1 delivered 2 interactions of its first episode, then died: the other 38 steps are whole 5-step
    # episodes or the episodes still open at the end; every history record is a whole episode
    history = result_history(tmp_path)
    assert c.episodes == len(history) >= 6
    assert all(abs(h["final"] - 5 * ray_fakes.REWARD_STEP) < 1e-9 for h in history)
    assert sum(result.env_steps_by_node.values()) == 40


def result_history(tmp_path: Path) -> list[dict]:
    from qdp_policy.core.checkpoint import load_checkpoint

    return load_checkpoint(tmp_path / "run" / "checkpoint.pt")["history"]


@pytest.mark.slow
def test_a_worker_whose_cloth_explodes_reports_it_and_carries_on_with_a_new_cloth() -> None:
    """EnvWorker in this process, its env's first step raising EpisodeFailed: the step reports a failed episode,
    the next call starts a new episode (a fresh reset) and delivers a transition."""
    from qdp_policy.core.env import EpisodeFailed
    from qdp_policy.core.train_config import load_train_config
    from qdp_policy.tools.actor import EnvWorker

    cfg = load_train_config(None, [*SMALL, "sim.grid_per_edge=8", "sim.time_step_s=0.004", "sim.grasp_radius_m=0.07"])
    worker = EnvWorker(0, cfg.to_dict(), None, [1, 2, 3])
    real_step, resets = worker.env.step, []
    real_reset = worker.env.reset

    def exploding_step(goal):
        worker.env.step = real_step
        raise EpisodeFailed("cloth exploded (test)")

    def counted_reset(rng, **kwargs):
        resets.append(1)
        return real_reset(rng, **kwargs)

    worker.env.step, worker.env.reset = exploding_step, counted_reset
    weights = [{k: v for k, v in worker.net.state_dict().items()}]
    try:
        first = worker.step(weights, 0, 1.0)
        assert first["kind"] == "episode_failed" and "exploded" in first["error"]
        second = worker.step(weights, 0, 1.0)
        assert second["kind"] == "transition" and second["episode_start"] is not None
        assert len(resets) == 2 and second["data"]["gray"].shape == (64, 64)
    finally:
        worker.close()


@pytest.mark.slow
def test_a_two_node_namespace_cluster_trains_through_the_death_of_one_nodes_worker(embedded_ray, tmp_path) -> None:
    """`ray start --head` and a second `ray start --address` in a private network namespace, one CPU each: the
    two real environment workers run one per node; node 1's is SIGKILLed mid-episode; the run finishes its steps
    with transitions from both nodes in its replay, one restart and one dropped episode counted. The Ray outside
    (this process's embedded one) still runs tasks after the cluster's `ray stop --force`, and the cluster's temp
    dir is gone."""
    import ray

    from qdp_policy.tools.local_cluster import namespace_available, run_in_namespace_cluster

    why = namespace_available()
    if why:
        pytest.skip(why)
    total = 8
    before = set(Path("/tmp").glob("qdp-ns-ray.*"))
    out = run_in_namespace_cluster([sys.executable, str(REPO / "tests" / "ray_cluster_driver.py"),
                                    str(tmp_path / "run"), str(total)], timeout_s=1200, cwd=REPO)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["ray_mode"].startswith("cluster 127.0.0.1:")
    assert report["killed"], "node 1's worker was never killed"
    c = report["counters"]
    assert c["env_steps"] == total == report["replay"] == sum(report["by_node"].values())
    assert set(report["by_node"]) == {"node_0", "node_1"} and min(report["by_node"].values()) >= 1
    assert c["worker_restarts"] == 1 and c["dropped_episodes"] == 1
    outside = ray.remote(lambda: os.getpid()).remote()
    assert ray.get(outside, timeout=60) != os.getpid(), "the namespace's `ray stop --force` reached this Ray"
    assert set(Path("/tmp").glob("qdp-ns-ray.*")) <= before, "the cluster's RAY_TMPDIR was left behind"


@pytest.mark.slow
@pytest.mark.parametrize("recipe", ["train_8x8.yaml", "train_mvp.yaml"])
def test_the_shipped_recipes_still_train_on_ray(recipe: str, tmp_path) -> None:
    """qdp_train with a shipped recipe (a few steps, one worker, updates from the second step) writes a checkpoint
    whose counters show the steps collected and the updates done, and whose config is the recipe's."""
    from qdp_policy.core.checkpoint import load_checkpoint
    from qdp_policy.core.train_config import load_train_config
    from qdp_policy.tools.train import main

    config = REPO / "config" / recipe
    run = tmp_path / "run"
    sets = ["total_env_steps=4", "workers=1", "warmup_env_steps=2", "episode_steps=2", "sdqn.batch_size=2",
            "updates_per_env_step=1", "device=cpu"]
    assert main(["--run-dir", str(run), "--config", str(config), *[a for s in sets for a in ("--set", s)]]) == 0
    payload = load_checkpoint(run / "checkpoint.pt")
    c = payload["counters"]
    assert c["env_steps"] == 4 and c["updates"] >= 2 and c["episodes"] + c["failed_episodes"] >= 1
    recorded, shipped = payload["train_config"], load_train_config(config).to_dict()
    assert recorded["method"] == shipped["method"] and recorded["net"] == shipped["net"]
    assert recorded["action"] == shipped["action"] and recorded["sim"] == shipped["sim"]
