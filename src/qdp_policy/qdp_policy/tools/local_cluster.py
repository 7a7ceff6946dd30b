"""A multi-node Ray cluster on this one machine, inside a private network namespace (tests and benches).

    result = run_in_namespace_cluster([sys.executable, "driver.py"], nodes=2, timeout_s=600)

`UNSHARE` gives the command network, PID and mount namespaces of its own (root needed). The network one has
only a loopback interface, so the nodes (`ray start --head` plus `ray start --address` per further node, one CPU
each and a custom resource `node_<k>`) and the driver can reach nothing but 127.0.0.1. The driver runs with
RAY_ADDRESS set to the head; the cluster is stopped when it exits. The PID namespace (with its own /proc) and a
Ray temp dir of its own (RAY_TMPDIR) keep it apart from any other Ray on the machine: the closing `ray stop
--force` sees and stops only this cluster's processes, never an embedded instance or a cluster a user runs beside
it, and the namespace's last processes die with it. A real cluster is started the same way, one `ray start` per machine
(docs/training_cluster.md).
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from qdp_policy.tools.ray_runtime import LOOPBACK_ENV

HEAD_PORT = 6380
"""The head's GCS port inside the namespace (nothing else listens there)."""
NODE_OBJECT_STORE_BYTES = 256 * 2**20
UNSHARE = ["unshare", "--net", "--pid", "--kill-child", "--mount-proc"]
"""Network, PID and mount namespaces of its own; the cluster dies with `unshare` (a timeout's kill included)."""


def node_resource(k: int) -> str:
    """The custom resource node k offers (one unit), to pin a worker to it."""
    return f"node_{k}"


def namespace_available() -> str | None:
    """None if this process may create a network namespace and PID namespace (`UNSHARE`), else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (util-linux, iproute2) not installed"
    probe = subprocess.run([*UNSHARE, "true"], capture_output=True, text=True, timeout=30)
    if probe.returncode != 0:
        return f"{shlex.join(UNSHARE)} failed (root or CAP_SYS_ADMIN needed): {probe.stderr.strip()}"
    return None


def cluster_script(command: list[str], nodes: int = 2, cpus_per_node: int = 1) -> str:
    """The bash script that runs in the namespace: loopback up, the nodes started, `command`, the nodes stopped."""
    ray = shlex.quote(str(Path(sys.executable).with_name("ray")))
    common = (f"--num-cpus={cpus_per_node} --object-store-memory={NODE_OBJECT_STORE_BYTES} "
              f"--node-ip-address=127.0.0.1 --disable-usage-stats")
    env = " ".join(f"{k}={shlex.quote(v)}" for k, v in LOOPBACK_ENV.items()
                   if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")  # that one would refuse the second node
    # Unset, not only left out: a process that ran an embedded instance exports it as 0, which refuses the second
    # node; inside this private namespace every node is on loopback anyway.
    lines = ["set -euo pipefail", "ip link set lo up", "unset RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER",
             f"export {env} RAY_AUTH_MODE=token",
             # Its own sessions and ray_current_cluster, so a host Ray's /tmp/ray is left as it was.
             'export RAY_TMPDIR="$(mktemp -d /tmp/qdp-ns-ray.XXXXXX)"',
             f"trap '{ray} stop --force >/dev/null 2>&1 || true; rm -rf \"$RAY_TMPDIR\"' EXIT",
             f"{ray} start --head --port={HEAD_PORT} --include-dashboard=false {common} "
             f"--resources={shlex.quote(json.dumps({node_resource(0): 1}))} >/dev/null"]
    for k in range(1, nodes):
        lines.append(f"{ray} start --address=127.0.0.1:{HEAD_PORT} {common} "
                     f"--resources={shlex.quote(json.dumps({node_resource(k): 1}))} >/dev/null")
    lines.append(f"RAY_ADDRESS=127.0.0.1:{HEAD_PORT} {shlex.join(command)}")
    return "\n".join(lines)


def run_in_namespace_cluster(command: list[str], nodes: int = 2, cpus_per_node: int = 1,
                             timeout_s: float = 900.0, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run `command` as the driver of a `nodes`-node cluster in a private network namespace; its output captured."""
    script = cluster_script(command, nodes, cpus_per_node)
    return subprocess.run([*UNSHARE, "bash", "-c", script], capture_output=True, text=True,
                          timeout=timeout_s, cwd=cwd)
