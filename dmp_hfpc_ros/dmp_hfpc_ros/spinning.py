"""Spinning a node on rclpy's EventsExecutor.

`EventsExecutor.spin()` stopped dispatching our callbacks on these wheels (rclpy 7.1.6)
while `spin_once` works, so nodes spin with this loop; `each` runs between spins
(e.g. the controller's held-state flush), `period` bounds the wait (s) and
`on_exit` runs before the node is destroyed (e.g. the recorder closing its bag).
"""
from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor


def spin_events(node, period: float = 0.1, each=None, executor: EventsExecutor | None = None,
                on_exit=None) -> None:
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
        if on_exit is not None:
            on_exit()
        node.destroy_node()
        rclpy.try_shutdown()
