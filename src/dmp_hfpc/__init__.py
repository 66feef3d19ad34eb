"""dmp_hfpc: learning hybrid force/position control from demonstration.

The ROS-free core (Conkey & Hermans, "Learning Task Constraints from
Demonstration for Hybrid Force/Position Control").  Nothing in this package
imports rclpy; the ROS nodes in dmp_hfpc_sim/, dmp_hfpc_control/ and
dmp_hfpc_learning/ only call it.

Subpackages, from the bottom layer up (docs/architecture.md): geometry; primitives,
robot, io; learning, control; execution, sim; loop, viz; experiments.  A layer imports
only from its own rank or below (tests/unit/test_layers.py).

Conventions used throughout:
- quaternions are (w, x, y, z) numpy arrays inside the core; ROS messages are
  (x, y, z, w) and the nodes convert at the boundary;
- wrenches are the force/torque the tool applies to the environment (N, N m);
- "base" is the robot base frame, "tool" the sphere-tip frame, "sensor" the
  wrist F/T frame and "constraint" the constraint frame C of the paper.
"""
__version__ = "0.1.0"
