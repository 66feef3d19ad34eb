"""The `robot` parameter every node declares: which arm (a description in
config/robots, dmp_hfpc.robot.description), so that `-p robot:=panda` sets the whole
graph's arm at once."""
from __future__ import annotations

from dmp_hfpc.robot.arm import DEFAULT_ROBOT
from dmp_hfpc.robot.description import RobotDescription, load_description


def declare_robot(node) -> RobotDescription:
    """The node's arm: its `robot` parameter (default DEFAULT_ROBOT) loaded; a
    DescriptionError (ValueError) names the description's file and field."""
    return load_description(str(node.declare_parameter("robot", DEFAULT_ROBOT).value))
