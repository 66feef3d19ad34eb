"""A rogue setpoint source: publish HybridCommands 10 m from the arm at RATE_HZ, with
run_id RUN_ID, until killed.  Prints how many it sent when it stops (SIGINT/SIGTERM).
usage: flood_commands.py RATE_HZ [RUN_ID]
"""
import signal
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dmp_hfpc_msgs.msg import HybridCommand


def main() -> None:
    rate, run_id = float(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 0
    rclpy.init()
    node = Node("flood_commands")
    pub = node.create_publisher(HybridCommand, "/hybrid_controller/command",
                                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    msg = HybridCommand(run_id=run_id)
    msg.pose.position.x, msg.pose.orientation.w = 10.0, 1.0
    msg.constraint_frame.w = 1.0
    msg.selection = [1.0] * 6
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    sent, period, due = 0, 1.0 / rate, time.perf_counter()
    while not stop:
        pub.publish(msg)
        sent += 1
        due += period
        while time.perf_counter() < due and not stop:
            pass
    print(f"sent {sent}", flush=True)


if __name__ == "__main__":
    main()
