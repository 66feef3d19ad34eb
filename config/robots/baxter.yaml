# Baxter's right arm as the paper used it (dmp_hfpc.robot.description reads this file).
name: baxter
# package://<package>/<path> (the example-robot-data wheel's share folder) or a file,
# relative to this file.
urdf: package://example-robot-data/robots/baxter_description/urdf/baxter.urdf
# The paper's Baxter carries the F/T sensor and tool in place of the electric gripper,
# so the right gripper's links (0.36 kg) go, with their joints.
remove_links: [right_gripper_base_link, r_gripper_l_finger, r_gripper_l_finger_tip,
               r_gripper_r_finger, r_gripper_r_finger_tip, right_gripper]
# The controlled joints, in the order of every joint vector; the others are locked at 0.
joints: [right_s0, right_s1, right_e0, right_e1, right_w0, right_w1, right_w2]
base_frame: base
# Where the F/T sensor is mounted; sensor_mount is the sensor frame in the flange frame
# (m, rad: roll-pitch-yaw about fixed x, y, z), z along the tool.
flange_frame: right_hand_link
sensor_mount: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
# The F/T sensor (Optoforce HEX-E class), the steel shaft and the plastic sphere (m, kg).
tool: {sensor_mass: 0.35, sensor_radius: 0.04, sensor_height: 0.035,
       shaft_radius: 0.005, shaft_length: 0.15, sphere_radius: 0.015}
# The base above the floor (m): Baxter stands on its pedestal.
base_height: 0.93
# Seed of the inverse kinematics that places the tool at each scene's start poses
# (rad): elbow up, wrist bent down, over the table.
ik_seed: [0.3, -0.6, 0.0, 1.6, 0.0, 1.0, 0.0]
# Baxter's shoulder spring on right_s1, which the URDF leaves out: tau = -stiffness
# (q - reference), fitted to the arm's gravity torque on s1 over the table workspace
# (residual under 6 N m; without it g_s1 reaches 54 N m there, over s1's 50 N m limit).
spring: {joint: right_s1, stiffness: 24.0, reference: -2.35}
# What the simulator draws about the base (no collision): the pedestal and the torso.
base_visuals:
  - {name: pedestal, type: cylinder, size: [0.18, 0.465], pos: [0.0, 0.0, -0.465], rgba: [0.2, 0.2, 0.22, 1.0]}
  - {name: torso, type: box, size: [0.14, 0.16, 0.3], pos: [-0.02, 0.0, 0.3], rgba: [0.6, 0.1, 0.1, 1.0]}
