# Hybrid force/position controller (dmp_hfpc_control hybrid_controller), paper eq. 1-4.
# Vector gains are (x, y, z, rx, ry, rz) in the constraint frame's axes.
hybrid_controller:
  ros__parameters:
    # Position law, eq. 2 (ours: critically damped-ish for the arm's ~2-5 kg
    # effective task-space mass with Lambda; 1/s^2 and 1/s).
    kp: [400.0, 400.0, 400.0, 300.0, 300.0, 300.0]
    kd: [40.0, 40.0, 40.0, 35.0, 35.0, 35.0]
    # Force law, eq. 4: the paper's Kf = diag(0.2), KI = diag(70), the integral
    # over a window Delta t (s).
    kf: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
    ki: [70.0, 70.0, 70.0, 70.0, 70.0, 70.0]
    integral_window: 1.0
    # Integral error scaling beta; 1 disables it.  A HybridCommand carries its own
    # beta (the pi_ies mode sends the paper's 0.001); this is used before any command.
    ies_beta: 1.0
    # Null-space posture PD (N m / rad, N m s / rad).
    null_kp: 5.0
    null_kd: 1.0
    # Safety stop above this contact force (N).
    force_limit: 40.0
