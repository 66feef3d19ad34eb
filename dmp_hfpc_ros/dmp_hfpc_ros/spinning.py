"""Spinning a node on rclpy's EventsExecutor.

`EventsExecutor.spin()` stopped dispatching our callbacks on these wheels (rclpy 7.1.6)
while `spin_once` works, so nodes spin with this loop; `each` runs between spins
(e.g. the controller's held-state flush) and `period` bounds the wait (s).
"""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor


def spin_events(node, period: float = 0.1, each=None, executor: EventsExecutor | None = None) -> None:
    """Spin until shutdown (SIGINT/SIGTERM), then destroy the node and shut rclpy down."""
    executor = executor or EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=period)
            if each is not None:
                each()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
