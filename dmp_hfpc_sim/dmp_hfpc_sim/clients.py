"""Command-line clients of the simulator bridge's services and its demonstrate action."""
from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from std_srvs.srv import Trigger
from tqdm import tqdm

from dmp_hfpc_msgs.action import RunDemonstration as RunDemonstrationAction
from dmp_hfpc_msgs.msg import Workspace
from dmp_hfpc_msgs.srv import ResetScene
from dmp_hfpc_ros.action_cli import run_action_client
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
    parser = argparse.ArgumentParser(description="Run the simulated kinesthetic demonstrator to its end, with a "
                                                 "progress bar; Ctrl-C cancels it (the hand lets go of the arm).")
    parser.add_argument("task", help='"slide", "bowl", "straight_down" or "angled"')
    parser.add_argument("--duration", type=float, default=0.0, help="s of sim time; 0 = the script's")
    parser.add_argument("--reset", default="", metavar="START_POSE",
                        help="reset the scene to this start pose first, tare over the simulator's reset_hold "
                             "s, and start then: the same demonstration every time in lockstep")
    parser.add_argument("--action", default="/sim/demonstrate")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=600.0, help="s of wall time for the demonstration")
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    goal = RunDemonstrationAction.Goal(task=args.task, duration=args.duration, reset_start_pose=args.reset)
    bar: list = []

    def progress(feedback) -> None:
        if not bar:
            bar.append(tqdm(total=round(feedback.duration, 2), unit="s", file=sys.stderr, dynamic_ncols=True,
                            bar_format="{l_bar}{bar}| {n:.2f}/{total} s of sim time [{elapsed}]"))
        bar[0].n = round(min(feedback.elapsed, feedback.duration), 2)
        bar[0].refresh()
    # The demonstration needs the simulator: its leaving ends the wait, named.
    simulator = "the simulator (sim_bridge)"
    watch = {"/sim/workspace": (Workspace, simulator)}
    sys.exit(run_action_client(RunDemonstrationAction, args.action, goal, timeout=args.timeout, wait=args.wait,
                               args=argv, watch=watch, owner=simulator, on_feedback=None if args.no_progress else progress,
                               on_end=lambda: bar and bar[0].close()))


def tare(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Tare the simulated F/T sensor (tool in free space).")
    parser.add_argument("--service", default="/ft_sensor/tare")
    parser.add_argument("--wait", type=float, default=10.0)
    parser.add_argument("--timeout", type=float, default=30.0)
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(remove_ros_args(argv)[1:])
    sys.exit(run_client(Trigger, args.service, Trigger.Request(), timeout=args.timeout, wait=args.wait, args=argv))
