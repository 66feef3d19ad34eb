"""Publish N JointState and N WrenchStamped messages at a fixed rate, then exit.

Waits until every topic has a subscriber, so that a recorder that subscribes on
discovery sees the whole burst; --at-once starts without waiting, as a simulator
does, and --silent advertises the topics and publishes nothing until killed.  Prints
the number sent per topic.
usage: publish_burst.py COUNT RATE_HZ [--forever] [--at-once] [--silent]
"""
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState


def main() -> None:
    count, rate = int(sys.argv[1]), float(sys.argv[2])
    forever = "--forever" in sys.argv
    rclpy.init()
    node = Node("publish_burst")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {"/joint_states": node.create_publisher(JointState, "/joint_states", qos),
            "/ft_sensor/wrench": node.create_publisher(WrenchStamped, "/ft_sensor/wrench", qos)}
    if "--silent" in sys.argv:
        while True:
            time.sleep(1.0)
    deadline = time.monotonic() + 30
    while "--at-once" not in sys.argv and any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            sys.exit("no subscriber appeared in 30 s")
        time.sleep(0.01)
    js, w = JointState(), WrenchStamped()
    js.name = [f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
    t0, k = time.monotonic(), 0
    while forever or k < count:
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(k, 1000)[0], (k % 1000) * 1_000_000
        js.position = [float(k)] * 7
        w.header.stamp = js.header.stamp
        w.wrench.force.z = float(k)
        pubs["/joint_states"].publish(js)
        pubs["/ft_sensor/wrench"].publish(w)
        k += 1
        delay = t0 + k / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    # Reliable delivery: the writers stay until every subscriber acknowledged everything.
    for topic, pub in pubs.items():
        if not pub.wait_for_all_acked(Duration(seconds=30)):
            sys.exit(f"{topic}: not every message was acknowledged within 30 s")
    print(f"sent {k} {k}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
