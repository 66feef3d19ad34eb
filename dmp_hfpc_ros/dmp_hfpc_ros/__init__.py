"""ROS glue shared by the dmp_hfpc nodes. No algorithms live here (see src/dmp_hfpc)."""
