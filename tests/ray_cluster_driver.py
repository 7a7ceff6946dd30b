"""The driver of the namespace-cluster training test (test_policy_ray.py): run inside
`qdp_policy.tools.local_cluster.run_in_namespace_cluster`, it trains a few steps with one real environment worker
per node, SIGKILLs node 1's worker right after it delivered a mid-episode transition (its next interaction, of
the same episode, is already running), and prints one JSON line: the counters, the transitions per node, what
replay holds and the pid it killed.

    python tests/ray_cluster_driver.py RUN_DIR TOTAL_STEPS
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

COARSEST_TINY = ["sim.grid_per_edge=8", "sim.time_step_s=0.004", "sim.grasp_radius_m=0.07",
                 "net.image_side_px=64", "net.channels=[4,8]", "net.stem_stride=2", "net.crop_px=8",
                 "net.crop_channels=[4]", "net.theta_hidden=16", "sdqn.batch_size=4", "workers=2", "episode_steps=3",
                 "warmup_env_steps=4", "updates_per_env_step=1", "weight_sync_every_updates=2",
                 "checkpoint_every_env_steps=4", "device=cpu"]
"""The coarsest physics and a small network: a few seconds a step."""


def main() -> int:
    import ray

    from qdp_policy.core.replay import ReplayBuffer
    from qdp_policy.core.train_config import load_train_config
    from qdp_policy.tools.local_cluster import node_resource
    from qdp_policy.tools.loop import run_training

    run_dir, total = Path(sys.argv[1]), int(sys.argv[2])
    cfg = load_train_config(None, [*COARSEST_TINY, f"total_env_steps={total}"])
    killed: dict = {}
    names: dict[str, str] = {}

    def kill_node_1_worker_mid_episode(w: int, message: dict) -> None:
        if not names:
            for node in ray.nodes():
                for k in range(4):
                    if node_resource(k) in node["Resources"]:
                        names[node["NodeID"]] = node_resource(k)
        if (not killed and names.get(message["node"]) == node_resource(1) and message["kind"] == "transition"
                and not message["data"]["episode_end"]):
            os.kill(message["pid"], signal.SIGKILL)
            killed.update(pid=message["pid"], worker=w)

    result = run_training(cfg, run_dir, on_result=kill_node_1_worker_mid_episode)
    replay = ReplayBuffer(cfg.replay_capacity, cfg.net.image_side_px)
    replay.load(run_dir / "replay.npz")
    print(json.dumps({"counters": result.counters.to_dict(), "ray_mode": result.ray_mode, "killed": killed,
                      "by_node": {names.get(k, k): v for k, v in result.env_steps_by_node.items()},
                      "replay": len(replay)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
