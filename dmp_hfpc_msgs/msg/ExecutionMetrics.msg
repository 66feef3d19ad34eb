# Figures of one task execution.
float64 position_error_rms      # m
float64 position_error_max      # m
float64 orientation_error_rms   # rad
float64 orientation_error_max   # rad
float64 force_error_rms         # N, along the constraint frame's z, in-contact phases
float64 peak_impact_force       # N, max |F| in the first contact window
float64 steady_state_force_error  # N, mean |F_d - F| over the last part of contact
uint32 contact_losses           # times contact was lost after first made
bool safety_stop
float64 duration                # s of sim time
