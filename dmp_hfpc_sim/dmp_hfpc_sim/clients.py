"""Command-line clients of the simulator bridge's services."""
from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from std_srvs.srv import Trigger

from dmp_hfpc_msgs.srv import ResetScene, RunDemonstration
from dmp_hfpc_ros.service_cli import run_client


def reset_scene(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Reset the simulated scene.")
    parser.add_argument("--scene", default="", help='"table" or "bowl" (default: configured)')
    parser.add_argument("--surface", default="", help='"plastic" or "sandpaper"')
    parser.add_argument("--table-height", type=float, default=0.0, help="m; 0 = scene default")
    parser.add_argument("--start-pose", default="", help="named start pose of the scene")
    parser.add_argument("--joints", type=float, nargs="*", default=[],
                        help="initial right-arm joint positions (rad, s0..w2)")
    parser.add_argument("--service", default="/sim/reset_scene")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=30.0)
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    request = ResetScene.Request(scene=args.scene, surface=args.surface,
                                 table_height=args.table_height, start_pose=args.start_pose,
                                 initial_joint_positions=args.joints)
    sys.exit(run_client(ResetScene, args.service, request, timeout=args.timeout,
                        wait=args.wait, args=argv))


def run_demonstration(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Start the simulated kinesthetic demonstrator.")
    parser.add_argument("task", help='"slide", "bowl", "straight_down" or "angled"')
    parser.add_argument("--duration", type=float, default=0.0, help="s of sim time; 0 = the script's")
    parser.add_argument("--service", default="/sim/run_demonstration")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=30.0)
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    request = RunDemonstration.Request(task=args.task, duration=args.duration)
    sys.exit(run_client(RunDemonstration, args.service, request, timeout=args.timeout, wait=args.wait, args=argv))


def tare(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Tare the simulated F/T sensor (tool in free space).")
    parser.add_argument("--service", default="/ft_sensor/tare")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=30.0)
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    sys.exit(run_client(Trigger, args.service, Trigger.Request(), timeout=args.timeout, wait=args.wait, args=argv))
