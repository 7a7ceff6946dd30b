"""Session-wide test setup: DDS stays on localhost before any test can create a ROS context, each test module on a
ROS domain of its own."""

from __future__ import annotations

import os
import random
from collections.abc import Iterator
from typing import Any

import pytest

try:
    from qdp_common.dds import ensure_localhost_dds
except ModuleNotFoundError as exc:  # pragma: no cover - only without a built workspace
    raise ImportError("qdp_common is not importable: run `bash scripts/setup.sh` (or scripts/test.sh)") from exc

# Before any rclpy import or rclpy.init(): the middleware reads these when a context starts.
ensure_localhost_dds()

GIVEN_DOMAIN = os.environ.get("ROS_DOMAIN_ID")
"""A ROS_DOMAIN_ID set for the whole run is kept; otherwise each test module gets one of its own."""
_unused_domains = list(range(20, 100))  # DDS ports stay below the ephemeral range (7400 + 250 per domain)
random.shuffle(_unused_domains)


DOMAIN_OF_MODULE: dict[str, str] = {}
"""The domain each test module of this run got."""


@pytest.fixture(scope="module", autouse=True)
def ros_domain(request: pytest.FixtureRequest) -> Iterator[str]:
    """The ROS domain of this module's processes and client nodes (graph_env() reads it): a fresh one per module,
    so that nothing an earlier module left on its domain (a stray process, the shared-memory ports of SIGKILLed
    nodes) reaches this module's graph."""
    if GIVEN_DOMAIN is None:
        os.environ["ROS_DOMAIN_ID"] = str(_unused_domains.pop() if _unused_domains else random.randint(20, 99))
    DOMAIN_OF_MODULE[request.module.__name__] = os.environ["ROS_DOMAIN_ID"]
    yield os.environ["ROS_DOMAIN_ID"]


@pytest.fixture
def ros_context() -> Iterator[Any]:
    """A private, initialised rclpy Context, shut down after the test (the global one stays untouched)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
