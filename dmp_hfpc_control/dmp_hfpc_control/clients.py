"""Command-line client of the controller's set_mode service."""
from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from dmp_hfpc.control.supervisor import SETTABLE_MODES
from dmp_hfpc_msgs.srv import SetControlMode
from dmp_hfpc_ros.service_cli import run_client


def set_mode(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Switch the hybrid controller's mode.")
    parser.add_argument("mode", choices=sorted(SETTABLE_MODES))
    parser.add_argument("--start-time", type=float, default=0.0, help="s of sim time to switch at; 0 = now")
    parser.add_argument("--service", default="/hybrid_controller/set_mode")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=10.0)
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    request = SetControlMode.Request(mode=SETTABLE_MODES[args.mode], start_time=args.start_time)
    sys.exit(run_client(SetControlMode, args.service, request, timeout=args.timeout,
                        wait=args.wait, args=argv))
