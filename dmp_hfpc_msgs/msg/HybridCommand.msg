# One setpoint of the hybrid force/position controller (paper eq. 1-4).
# Everything is in the robot base frame unless a field says otherwise.
# Published by the DMP server at its setpoint_rate of sim time, stamped with the
# joint state it was computed from; the controller evaluates it at each later state.

uint8 PHASE_NONE=0
uint8 PHASE_MAKING_CONTACT=1
uint8 PHASE_IN_CONTACT=2
uint8 PHASE_BREAKING_CONTACT=3

# The execution this setpoint belongs to (SetControlMode.run_id): the controller drops
# a command of another run unread.  First in the message, at a fixed offset of the CDR
# bytes (4), so that it is read without deserialising.
uint64 run_id

std_msgs/Header header

# When the next setpoint is due (sim time); zero: none is scheduled (the run is over).
builtin_interfaces/Time next_stamp

# Desired tool pose x_d (m, unit quaternion x,y,z,w), twist xdot_d (m/s, rad/s)
# and acceleration xddot_d (m/s^2, rad/s^2), all of the tool frame in the base frame.
geometry_msgs/Pose pose
geometry_msgs/Twist twist
geometry_msgs/Accel accel

# Orientation of the constraint frame C in the base frame (x,y,z,w).
geometry_msgs/Quaternion constraint_frame

# Diagonal of the selection matrix S, expressed in the constraint frame, ordered
# (x, y, z, rx, ry, rz). Each value is in [0, 1]: 1 selects position control,
# 0 force control; values in between blend the two laws (paper eq. 14).
float64[6] selection

# Desired force magnitude along the constraint frame's z axis (N, force the tool
# applies to the environment), and the same desired wrench in the base frame.
float64 force_desired
geometry_msgs/Wrench wrench_desired

# Integral error scaling (IES) factor beta in [0, 1); 1 disables IES.
float64 ies_beta

string phase_name
uint8 phase_type
