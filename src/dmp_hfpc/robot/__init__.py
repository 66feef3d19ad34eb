"""The robot: its description (URDF, tool, joints), the Pinocchio arm and the F/T sensor's conventions."""
from dmp_hfpc.robot.arm import (DEFAULT_ROBOT, ARM_JOINTS, urdf_joints, sensor_placement, Arm)
from dmp_hfpc.robot.description import (STEEL_DENSITY, PLASTIC_DENSITY, ROBOTS_DIR, ToolSpec, GravitySpring,
    BaseVisual, RobotDescription, urdf_packages, DescriptionError, resolve_package_uri, load_description)
from dmp_hfpc.robot.ft_sensor import (GRAVITY, LOWPASS_CUTOFF, LOWPASS_ORDER, cross3, weight_reading,
    contact_wrench, contact_wrenches, LowPass)

__all__ = [
    'DEFAULT_ROBOT', 'ARM_JOINTS', 'urdf_joints', 'sensor_placement', 'Arm', 'STEEL_DENSITY',
    'PLASTIC_DENSITY', 'ROBOTS_DIR', 'ToolSpec', 'GravitySpring', 'BaseVisual', 'RobotDescription',
    'urdf_packages', 'DescriptionError', 'resolve_package_uri', 'load_description', 'GRAVITY',
    'LOWPASS_CUTOFF', 'LOWPASS_ORDER', 'cross3', 'weight_reading', 'contact_wrench', 'contact_wrenches',
    'LowPass',
]
