# Franka Emika Panda (1 kHz torque control through FCI), the F/T sensor on its flange in
# place of the Franka Hand (dmp_hfpc.robot.description reads this file).
name: panda
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
# The hand and its fingers go: the sensor and the tool are mounted on the flange.
remove_links: [panda_hand, panda_hand_tcp, panda_leftfinger, panda_rightfinger]
joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
base_frame: panda_link0
# panda_link8 is the flange (ISO 9409), 0.107 m past joint 7's axis.
flange_frame: panda_link8
sensor_mount: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
tool: {sensor_mass: 0.35, sensor_radius: 0.04, sensor_height: 0.035,
       shaft_radius: 0.005, shaft_length: 0.15, sphere_radius: 0.015}
# On a stand 0.80 m above the floor.  Not yet laid out against the scenes' tables
# (issue 15: the Panda's start poses and scenes are not done).
base_height: 0.80
# Franka's "ready" pose: elbow up, the flange pointing down.
ik_seed: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
base_visuals:
  - {name: stand, type: cylinder, size: [0.12, 0.40], pos: [0.0, 0.0, -0.40], rgba: [0.2, 0.2, 0.22, 1.0]}
