"""The 1 kHz loop in one process: the simulator bridge, the hybrid controller and
the DMP server, three nodes composed on one executor (ROS 2's manual composition).

Each node keeps its name, parameters, topics and services, so the graph a user
sees is the one the separate processes make; only the transport differs.  Between
nodes of one process, Fast DDS hands a message to the subscriber in the
publisher's call (intra-process delivery), and the simulator's loop runs the
controller's and the server's callbacks on its own thread between two steps.
Measured on a 2-core machine (benchmarks/bench_graph.py): a message between two
processes costs about 110 us of CPU to publish and 110 us to take, two thread
wake-ups in the receiving process; within this process it costs 10-25 us and
wakes nothing.  ros2_control makes the same choice: its hardware interface and
its controllers share one process and one loop.

Parameters: pass each node's parameters file (`--params-file`, keyed by node
name).  A `-p name:=value` on the command line goes to every node here that
declares `name`; a parameter that two of them declare (`state_input`,
`wrench_topic`, `command_timeout`) belongs in a file, under the node's name.

The services of the DMP server run on their own thread (an execute waits there
for its run), as in the server's own process.  The recorder is not composed: it
writes bags to disk and takes its topics only while it records.
"""
from __future__ import annotations

from rclpy.experimental import EventsExecutor

from dmp_hfpc_control.hybrid_controller_node import HybridControllerNode
from dmp_hfpc_learning.dmp_server_node import DmpServer, start_services
from dmp_hfpc_ros.spinning import init
from dmp_hfpc_sim.sim_bridge_node import SimBridge, serve


def main(args: list[str] | None = None) -> None:
    init(args)
    sim = SimBridge()
    controller = HybridControllerNode()
    server = DmpServer()
    executor = EventsExecutor()
    executor.add_node(controller)
    executor.add_node(server)
    serve(sim, executor, each=controller.flush, on_exit=start_services(server), hosted=(server, controller))


if __name__ == "__main__":
    main()
