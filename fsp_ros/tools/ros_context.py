"""An rclpy Context of its own on a given ROS domain, for the probe node of a benchmark or a test."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import rclpy
from rclpy.context import Context


@contextlib.contextmanager
def probe_context(domain: int) -> Iterator[Context]:
    """An initialised rclpy Context on ``domain`` for the probe, shut down on exit."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
