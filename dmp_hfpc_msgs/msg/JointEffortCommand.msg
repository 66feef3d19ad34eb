# Joint torques for the controlled arm, answering one /joint_states message.
# header.stamp: sim time at which the command was computed.
# state_stamp:  header.stamp of the sensor_msgs/JointState this command answers;
#               the simulator's lockstep mode waits for exactly this stamp.
std_msgs/Header header
builtin_interfaces/Time state_stamp
string[] name
float64[] effort   # N m, one per name
uint8 mode         # the controller's mode when it computed this (ControllerState.MODE_*)
