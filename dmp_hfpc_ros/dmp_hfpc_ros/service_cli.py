"""One-shot service clients for the command line.

Every service of the graph gets a client executable because ros2cli is not
always installed.  A client prints the response's fields and exits 0 when
`success` is true, 1 when the server answered `success=false`, 2 when the
service could not be reached in time, and 3 when a node the call waits on left the
graph before the answer (dmp_hfpc_ros.liveliness: within about a second).
"""
from __future__ import annotations

import sys
import time
from typing import Any

import rclpy
from rclpy.node import Node

from .liveliness import Watch

EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE, EXIT_NODE_LEFT = 0, 1, 2, 3


class NodeLeft(RuntimeError):
    """A node the call was waiting on left the graph (its liveliness lapsed)."""


def call_service(srv_type: Any, service: str, request: Any, *, timeout: float = 10.0,
                 wait: float = 10.0, node_name: str = "dmp_hfpc_client",
                 watch: dict[str, tuple[Any, str]] | None = None) -> Any | None:
    """Call `service` once and return its response, or None if unreachable.

    wait: s to wait for the server to appear; timeout: s to wait for the answer.
    watch: {topic: (message type, who publishes it)} of publishers offering a
    liveliness lease (liveliness.announcing); NodeLeft names the one that lapses
    while the answer is awaited.  rclpy must already be initialised.
    """
    node = Node(node_name)
    try:
        watches = {who: Watch().subscribe(node, msg_type, topic) for topic, (msg_type, who) in (watch or {}).items()}
        client = node.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=wait):
            return None
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if left := [who for who, w in watches.items() if w.lost]:
                client.remove_pending_request(future)
                raise NodeLeft(f"{' and '.join(left)} left the graph while {service} was running "
                               "(no liveliness for a lease: its process died?)")
        if not future.done():
            client.remove_pending_request(future)
            return None
        return future.result()
    finally:
        node.destroy_node()


def format_response(response: Any) -> str:
    """Human-readable `field: value` lines of a response message."""
    lines = []
    for field in response.get_fields_and_field_types():
        value = getattr(response, field)
        if hasattr(value, "get_fields_and_field_types"):
            inner = format_response(value).replace("\n", "\n  ")
            lines.append(f"{field}:\n  {inner}")
        elif isinstance(value, (list, tuple)) and value and hasattr(value[0], "get_fields_and_field_types"):
            lines.append(f"{field}:")
            for item in value:
                lines.append("  - " + format_response(item).replace("\n", "\n    "))
        else:
            lines.append(f"{field}: {list(value) if hasattr(value, 'tolist') else value}")
    return "\n".join(lines)


def run_client(srv_type: Any, service: str, request: Any, *, timeout: float, wait: float,
               args: list[str] | None = None, watch: dict[str, tuple[Any, str]] | None = None) -> int:
    """Initialise rclpy, call the service, print the answer; return the exit code."""
    rclpy.init(args=args)
    try:
        response = call_service(srv_type, service, request, timeout=timeout, wait=wait, watch=watch)
    except NodeLeft as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_NODE_LEFT
    finally:
        rclpy.try_shutdown()
    if response is None:
        print(f"error: service {service} did not answer within {wait + timeout:.0f} s "
              "(is its node running, with the same ROS_DOMAIN_ID?)", file=sys.stderr)
        return EXIT_UNREACHABLE
    print(format_response(response))
    return EXIT_OK if getattr(response, "success", True) else EXIT_REFUSED
