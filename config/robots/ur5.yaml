# Universal Robots UR5 (a 6-joint arm: no null space), the F/T sensor on tool0
# (dmp_hfpc.robot.description reads this file).
name: ur5
urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
# The URDF's root; base_link sits on it unrotated.
base_frame: world
# tool0: the flange frame (z out of the flange).
flange_frame: tool0
sensor_mount: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
tool: {sensor_mass: 0.35, sensor_radius: 0.04, sensor_height: 0.035,
       shaft_radius: 0.005, shaft_length: 0.15, sphere_radius: 0.015}
# On a stand 0.80 m above the floor.  Not yet laid out against the scenes' tables
# (issue 15: the UR5's start poses and scenes are not done).
base_height: 0.80
# Elbow up, the flange pointing down.
ik_seed: [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
base_visuals:
  - {name: stand, type: cylinder, size: [0.10, 0.40], pos: [0.0, 0.0, -0.40], rgba: [0.2, 0.2, 0.22, 1.0]}
