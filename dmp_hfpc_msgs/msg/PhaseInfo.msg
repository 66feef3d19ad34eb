# One phase of a segmented demonstration or learned task.
uint8 TYPE_MAKING_CONTACT=1
uint8 TYPE_IN_CONTACT=2
uint8 TYPE_BREAKING_CONTACT=3

string name
uint8 type
float64 start_time      # s from the start of the demonstration
float64 end_time        # s
uint32 samples
# Fit errors of the learned DMPs on this phase's demonstration (0 when unlearned).
float64 position_rmse      # m
float64 orientation_rmse   # rad
float64 frame_rmse         # rad, constraint frame
float64 force_rmse         # N, force magnitude
