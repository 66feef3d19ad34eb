# One simulator step (or robot cycle) as the 1 kHz loop needs it: the arm's joint
# state and the F/T reading of the same instant in one message, so that the
# controller and the DMP server take one message per step and pair nothing
# (franka_msgs/FrankaRobotState bundles a robot's state the same way).  The same
# data also goes out as sensor_msgs/JointState on /joint_states and as
# geometry_msgs/WrenchStamped on /ft_sensor/wrench, for everything else.
std_msgs/Header header          # stamp: the instant (sim time in simulation); frame_id: the F/T sensor frame
string[] name                   # joint names, as in sensor_msgs/JointState
float64[] position              # rad
float64[] velocity              # rad/s
float64[] effort                # N m, the torques applied in the step that ended here
geometry_msgs/Wrench wrench     # the F/T reading (tared, sensor axes; N, N m) at the same instant
