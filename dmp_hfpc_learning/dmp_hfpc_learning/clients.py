"""Command-line clients of the recorder services (`ros2 run dmp_hfpc_learning ...`)."""
from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from dmp_hfpc_msgs.srv import StartRecording, StopRecording
from dmp_hfpc_ros.service_cli import run_client


def _parser(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--wait", type=float, default=10.0, help="s to wait for the service")
    parser.add_argument("--timeout", type=float, default=30.0, help="s to wait for the answer")
    return parser


def start_recording(argv: list[str] | None = None) -> None:
    parser = _parser("Start recording a rosbag2 MCAP bag.")
    parser.add_argument("--bag", default="", help="bag directory to create (default: timestamped)")
    parser.add_argument("--topics", nargs="*", default=[], help="topics (default: the recorder's)")
    parser.add_argument("--service", default="/recorder/start")
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    request = StartRecording.Request(bag_path=args.bag, topics=args.topics)
    sys.exit(run_client(StartRecording, args.service, request, timeout=args.timeout,
                        wait=args.wait, args=argv))


def stop_recording(argv: list[str] | None = None) -> None:
    parser = _parser("Stop the running recording and finish its bag.")
    parser.add_argument("--service", default="/recorder/stop")
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    sys.exit(run_client(StopRecording, args.service, StopRecording.Request(),
                        timeout=args.timeout, wait=args.wait, args=argv))
