# The scene's support surface (the table top, which the bowl stands on), as the
# simulator built it: the hybrid controller's motion envelope keeps the tool in a box
# about it (dmp_hfpc.control.envelope: workspace_margin, workspace_depth, workspace_height).
# Published on /sim/workspace, transient local, at start-up and after each reset_scene.
std_msgs/Header header               # frame_id: the robot's base; stamp: sim time of the scene
string scene                         # dmp_hfpc.sim.world.SCENES
geometry_msgs/Point support_min      # m, base: the surface's lower corner
geometry_msgs/Point support_max      # m, base: its upper corner
