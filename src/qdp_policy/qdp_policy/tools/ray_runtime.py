"""Where training and evaluation run their workers: an embedded local Ray on loopback, or a running cluster.

    with ray_session(address=None, workers=2):   # embedded: this machine's cores, every socket on 127.0.0.1
        ...
    with ray_session(address="10.0.0.5:6379", workers=64):   # joins `ray start --head` on that machine
        ...

The embedded instance starts no dashboard, reports no usage, has a bounded object store and stays on loopback:
`RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0` makes its processes bind and connect to 127.0.0.1 (by default they use the
machine's first network address even for a one-node instance), and an HTTP proxy on a closed loopback port
stops the one outbound request a Ray 2.60 head makes with usage stats off (its usage module asks the cloud
metadata address, 169.254.169.254, which cloud it runs on before it checks whether reporting is enabled).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

OBJECT_STORE_BYTES = 512 * 2**20
"""The embedded instance's object store: transitions and weights are a few MB at a time."""

CLOSED_LOOPBACK_PROXY = "http://127.0.0.1:9"
"""The discard port, closed here: an HTTP request sent through it fails at once, without leaving the machine."""

LOOPBACK_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
    "http_proxy": CLOSED_LOOPBACK_PROXY,
    "HTTP_PROXY": CLOSED_LOOPBACK_PROXY,
    "https_proxy": CLOSED_LOOPBACK_PROXY,
    "HTTPS_PROXY": CLOSED_LOOPBACK_PROXY,
    "no_proxy": "127.0.0.1,localhost",
    "NO_PROXY": "127.0.0.1,localhost",
}
"""The environment of an embedded instance and of the test clusters' `ray start`: loopback only (module doc)."""


class RayPlacementError(RuntimeError):
    """More workers were asked for than the Ray instance has CPUs for; the message says what to do."""


def cluster_address(address: str | None) -> str | None:
    """The cluster to join: `address`, else the RAY_ADDRESS environment variable, else None (embedded)."""
    return address or os.environ.get("RAY_ADDRESS") or None


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """`values` set in os.environ (inherited by the processes Ray starts), the previous values back afterwards."""
    before = {key: os.environ.get(key) for key in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for key, value in before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def ray_session(address: str | None = None, workers: int = 1, num_cpus: int | None = None) -> Iterator[str]:
    """Ray for the duration of the block; yields "embedded", "cluster ADDR" or "already running".

    `address` (or RAY_ADDRESS): join that cluster. Otherwise an embedded instance with `num_cpus` (default the
    machine's cores) is started and shut down afterwards. A Ray already initialised in this process (a test's
    shared instance) is used as it is and left running. `workers` one-CPU workers must fit the embedded
    instance's CPUs (RayPlacementError otherwise); on a cluster they are checked when placed.
    """
    import ray

    if ray.is_initialized():
        yield "already running"
        return
    joined = cluster_address(address)
    if joined:
        ray.init(address=joined, log_to_driver=True)
        try:
            yield f"cluster {joined}"
        finally:
            ray.shutdown()
        return
    cpus = num_cpus or os.cpu_count() or 1
    if workers > cpus:
        raise RayPlacementError(f"{workers} workers need {workers} CPUs, this machine's embedded Ray has {cpus}; "
                                f"use --workers {cpus} or less, or join a cluster with --ray-address "
                                f"(docs/training_cluster.md)")
    with _environment(LOOPBACK_ENV), _single_node_constant():
        ray.init(num_cpus=cpus, include_dashboard=False, object_store_memory=OBJECT_STORE_BYTES,
                 _node_ip_address="127.0.0.1", log_to_driver=True)
        try:
            yield "embedded"
        finally:
            ray.shutdown()


@contextlib.contextmanager
def _single_node_constant() -> Iterator[None]:
    """Ray reads RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER once, when `ray` is first imported (into
    `ray._private.ray_constants.ENABLE_RAY_CLUSTER`); this process may have imported it before the variable was
    set, so the constant is set too while the instance starts and runs. The processes Ray starts read the
    variable."""
    from ray._private import ray_constants

    before = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
