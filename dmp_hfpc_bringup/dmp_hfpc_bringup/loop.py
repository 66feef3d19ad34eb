"""The 1 kHz loop in one process: the simulator bridge, the hybrid controller and
the DMP server, three nodes composed on one executor (ROS 2's manual composition).

Each node keeps its name, parameters, services and monitoring topics; the 1 kHz
path between them is no topic but a call, as ros2_control's controller manager
reads its hardware interface, updates its controllers and writes the commands in
one loop: for each state the simulator's loop asks the tick order
(dmp_hfpc.loop.tick.TickOrder, which the in-process runner execute_task hosts too)
to tick the server's run (its setpoint goes straight to the controller), then the
controller, then to tell the server the controller's mode, and steps the physics with
the torques.  Lockstep's topics give the same order.  The 1 kHz
topics (/arm_state, /joint_states, the wrench, the effort command, the setpoints)
are still published, for any subscriber outside (a recorder, a monitor), and
only then.  Measured on a 2-core machine (benchmarks/bench_graph.py): a message
between two processes costs about 110 us of CPU to publish and 110 us to take
(two thread wake-ups), one between two nodes of a process 10-25 us and one
executor spin of 40-100 us; the loop's three messages per step cost more than
the control law.  Consequences: the composed controller takes its setpoints from
the composed server only, and services and timers run between steps (every
dmp_hfpc.loop.stepping.SPIN_EVERY steps in lockstep, while waiting for the next tick in
realtime).  The nodes are the separate topology's, without the topic seams their own
`main` adds.

Parameters: pass each node's parameters file (`--params-file`, keyed by node
name).  A `-p name:=value` on the command line goes to every node here that
declares `name`; a parameter that two of them declare (`state_input`,
`wrench_topic`, `command_timeout`) belongs in a file, under the node's name.

The services of the DMP server run on their own thread (an execute waits there
for its run), as in the server's own process.  The recorder is not composed: it
writes bags to disk and takes its topics only while it records.
"""
from __future__ import annotations

import numpy as np
from rclpy.experimental import EventsExecutor

from dmp_hfpc.loop.session import SimState
from dmp_hfpc.loop.stepping import InProcessAnswers
from dmp_hfpc.loop.tick import TickOrder

from dmp_hfpc_control.hybrid_controller_node import HybridControllerNode
from dmp_hfpc_learning.dmp_server_node import DmpServer
from dmp_hfpc_learning.services import start_services
from dmp_hfpc_ros.spinning import init
from dmp_hfpc_sim.sim_bridge_node import SimBridge, serve


def main(args: list[str] | None = None) -> None:
    init(args)
    controller = HybridControllerNode()
    server = DmpServer()
    order = TickOrder(server, controller)

    def answer(t_ns: int, state: SimState) -> tuple[np.ndarray, int]:
        result = order.answer(t_ns, state.positions, state.velocities, state.wrench)
        return result.tau, result.mode

    sim = SimBridge(InProcessAnswers(answer))
    executor = EventsExecutor()
    executor.add_node(controller)
    executor.add_node(server)
    serve(sim, executor, on_exit=start_services(server), hosted=(server, controller))


if __name__ == "__main__":
    main()
