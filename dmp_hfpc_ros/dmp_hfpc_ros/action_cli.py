"""One-shot action clients for the command line.

A client sends one goal, hands each feedback message to a callback (a progress bar),
and prints the result's fields.  Ctrl-C cancels the goal and still prints the result
the server sends for it.  Exit codes are service_cli's: 0 when the result's `success`
is true, 1 when it is false (refused, failed or cancelled), 2 when the server could not
be reached or did not finish in time, 3 when a node the goal waits on left the graph.
"""
from __future__ import annotations

import sys
import time
from typing import Any, Callable

import rclpy
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .liveliness import Watch
from .service_cli import EXIT_NODE_LEFT, EXIT_OK, EXIT_REFUSED, EXIT_UNREACHABLE, NodeLeft, format_response

CANCEL_WAIT = 10.0        # s a cancelled goal's result is waited for
# s a result is still waited for after a watched node left: the action's own server, or another
# node, whose leaving the server answers (a clean stop sends the result as its nodes go).
OWNER_GRACE, OTHER_GRACE = 0.25, 1.0


def _spin_until(node: Node, future, seconds: float, check: Callable[[], None] = lambda: None) -> bool:
    """Spin node until future is done or `seconds` pass (check() between spins); whether it is done."""
    end = time.monotonic() + seconds
    while not future.done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        check()
    return future.done()


def run_action_client(action_type: Any, name: str, goal: Any, *, timeout: float, wait: float,
                      args: list[str] | None = None, watch: dict[str, tuple[Any, str]] | None = None,
                      owner: str | None = None,
                      on_feedback: Callable[[Any], None] | None = None,
                      on_end: Callable[[], None] | None = None) -> int:
    """Initialise rclpy, send `goal` to the action `name`, feed its feedback messages to
    on_feedback, call on_end before printing the result; return the exit code.
    wait: s for the server to appear and accept; timeout: s for the result.  watch as
    service_cli.call_service's; owner: which of its nodes (a value's name) serves the
    action.  A result is waited for OWNER_GRACE after the owner left, OTHER_GRACE after
    another did."""
    # No rclpy signal handler: Ctrl-C raises KeyboardInterrupt here, which cancels the goal.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("dmp_hfpc_action_client")
    ended = False

    def end() -> None:
        nonlocal ended
        if on_end is not None and not ended:
            on_end()
        ended = True
    try:
        watches = {who: Watch().subscribe(node, msg_type, topic) for topic, (msg_type, who) in (watch or {}).items()}
        lost_at: list[float] = []

        def check() -> None:
            if left := [who for who, w in watches.items() if w.lost]:
                lost_at[:] = lost_at or [time.monotonic()]
                grace = OWNER_GRACE if owner in left else OTHER_GRACE
                if time.monotonic() - lost_at[0] >= grace:
                    raise NodeLeft(f"{' and '.join(left)} left the graph while {name} was running "
                                   "(no liveliness for a lease: its process died?)")
        client = ActionClient(node, action_type, name)
        if not client.wait_for_server(timeout_sec=wait):
            print(f"error: action {name} is not available after {wait:.0f} s (is its node running, with the "
                  "same ROS_DOMAIN_ID?)", file=sys.stderr)
            return EXIT_UNREACHABLE
        # A watched node that died before its liveliness was first seen would never be missed.
        end_seen = time.monotonic() + wait
        while not all(w.seen for w in watches.values()) and time.monotonic() < end_seen:
            rclpy.spin_once(node, timeout_sec=0.05)
        if unseen := [who for who, w in watches.items() if not w.seen]:
            print(f"error: {' and '.join(unseen)} not alive after {wait:.0f} s (is it running, with the same "
                  "ROS_DOMAIN_ID?)", file=sys.stderr)
            return EXIT_UNREACHABLE
        sent = client.send_goal_async(goal, feedback_callback=(lambda m: on_feedback(m.feedback)) if on_feedback else None)
        if not _spin_until(node, sent, wait):
            print(f"error: action {name} did not answer the goal within {wait:.0f} s", file=sys.stderr)
            return EXIT_UNREACHABLE
        handle = sent.result()
        if not handle.accepted:
            print(f"error: action {name} rejected the goal", file=sys.stderr)
            return EXIT_REFUSED
        result = handle.get_result_async()
        try:
            if not _spin_until(node, result, timeout, check):
                end()
                print(f"error: action {name} did not finish within {timeout:.0f} s: cancelling it", file=sys.stderr)
                handle.cancel_goal_async()
                _spin_until(node, result, CANCEL_WAIT)
                return EXIT_UNREACHABLE
        except KeyboardInterrupt:
            end()
            print("cancelling the goal (Ctrl-C again to leave without its result)", file=sys.stderr)
            handle.cancel_goal_async()
            if not _spin_until(node, result, CANCEL_WAIT, check):
                print(f"error: no result within {CANCEL_WAIT:.0f} s of the cancel", file=sys.stderr)
                return EXIT_UNREACHABLE
        end()
        answer = result.result().result
        print(format_response(answer))
        return EXIT_OK if getattr(answer, "success", True) else EXIT_REFUSED
    except NodeLeft as exc:
        end()
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_NODE_LEFT
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
