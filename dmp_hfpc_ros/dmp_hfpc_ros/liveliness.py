"""Knowing within a second that a node left the graph, as DDS liveliness tells it.

A process killed outright (SIGKILL, a crash) says nothing on its way out, and DDS
discovery forgets its participant only when the participant's lease runs out (20 s
with Fast DDS's defaults).  A publisher that offers AUTOMATIC liveliness with a
short lease is asserted alive by its DDS participant, from DDS's own threads, however
busy the node's Python is; a subscriber asking for the same lease is told
(`liveliness` event) when no assertion came for a lease.  The controller's state and
the DMP server's setpoints are published so (`announcing`), and what waits on those
nodes watches them (`Watch`): the execute client and the server's run.
"""
from __future__ import annotations

from typing import Any, Callable

from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import LivelinessPolicy, QoSProfile, ReliabilityPolicy

LEASE = 1.0          # s without a liveliness assertion after which a publisher counts as gone


def announcing(qos: QoSProfile) -> QoSProfile:
    """qos with AUTOMATIC liveliness and the LEASE: for the publishers that are watched.
    Subscribers that ask for no lease (the default) stay compatible."""
    return QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                      durability=qos.durability, liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=LEASE))


class Watch:
    """Watches the publishers of a topic (offering `announcing`'s QoS): `lost` turns
    true, and on_lost() is called once, when the last one that was alive stops
    asserting its liveliness.  Nothing is decided before one was seen alive.

    `subscribe` makes a subscription of its own, for a node that takes no messages
    on the topic; a node that does passes `event_callbacks` to its subscription and
    asks for the lease with `announcing`."""

    def __init__(self, on_lost: Callable[[], None] | None = None):
        self.seen = False
        self.lost = False
        self._on_lost = on_lost
        self.event_callbacks = SubscriptionEventCallbacks(liveliness=self._changed)

    def subscribe(self, node: Node, msg_type: Any, topic: str) -> "Watch":
        # Best effort and raw: the messages themselves are not wanted, only the events.
        qos = announcing(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.subscription = node.create_subscription(msg_type, topic, lambda _data: None, qos, raw=True,
                                                     event_callbacks=self.event_callbacks)
        return self

    def _changed(self, info) -> None:
        if info.alive_count > 0:
            self.seen, self.lost = True, False
        elif self.seen and not self.lost:
            self.lost = True
            if self._on_lost is not None:
                self._on_lost()
