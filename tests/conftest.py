"""Session-wide test setup: DDS stays on localhost before any test can create a ROS context."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

try:
    from qdp_common.dds import ensure_localhost_dds
except ModuleNotFoundError as exc:  # pragma: no cover - only without a built workspace
    raise ImportError("qdp_common is not importable: run `bash scripts/setup.sh` (or scripts/test.sh)") from exc

# Before any rclpy import or rclpy.init(): the middleware reads these when a context starts.
ensure_localhost_dds()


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
