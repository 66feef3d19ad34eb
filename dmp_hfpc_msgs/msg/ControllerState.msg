# State of the hybrid controller, published once per control tick.

uint8 MODE_GRAVITY_COMPENSATION=0
uint8 MODE_HOLD=1
uint8 MODE_HYBRID=2
uint8 MODE_SAFETY_STOP=3

std_msgs/Header header
builtin_interfaces/Time state_stamp   # stamp of the joint state this tick answered

# Tool frame pose and twist in the base frame.
geometry_msgs/Pose tool_pose
geometry_msgs/Twist tool_twist

# Sensed wrench the tool applies to the environment, in the base frame and in
# the constraint frame (N, N m).
geometry_msgs/Wrench wrench_base
geometry_msgs/Wrench wrench_constraint

# Pose error x_d - x in the base frame: position (m) and rotation vector (rad).
geometry_msgs/Vector3 position_error
geometry_msgs/Vector3 orientation_error
# Force error F_d - F along the constraint frame's z axis (N).
float64 force_error

float64[6] selection        # the S diagonal in use, constraint frame
geometry_msgs/Quaternion constraint_frame
uint8 mode
bool safety_stop
string safety_reason
bool command_stale          # true while the setpoint watchdog holds the pose
float64 compute_time        # s of wall time this tick took from the decoded state to the torques (publishing excluded)
