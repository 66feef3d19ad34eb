"""The main demo's driver, a service client of the running graph (scripts/graph.sh):
record a kinesthetic slide on sandpaper, learn it, execute it with the learned
constraint frame and with the world frame, print both runs' errors side by side
and write a report (markdown + PNG) into the output folder.

usage: python scripts/demo_pipeline.py OUTPUT_DIR   (the graph's cwd must be OUTPUT_DIR)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node

from dmp_hfpc.viz.report import load_log, metrics_table, plot_runs
from dmp_hfpc_msgs.msg import ControllerState
from dmp_hfpc_msgs.srv import (ExecuteTask, LearnTask, ResetScene, RunDemonstration, SetControlMode,
                               StartRecording, StopRecording)

TASK = "slide_sandpaper"
ROWS = [("position_error_rms", "pose error RMS (mm)", 1e3), ("position_error_max", "pose error max (mm)", 1e3),
        ("force_error_rms", "force error RMS along C z (N)", 1.0),
        ("steady_state_force_error", "steady-state force error (N)", 1.0),
        ("peak_impact_force", "peak impact force (N)", 1.0), ("duration", "duration (s)", 1.0)]


class Driver(Node):
    def __init__(self) -> None:
        super().__init__("demo_driver")
        self.sim_time = 0.0
        self._service_clients = {}
        # Sim time from the controller's state (200 Hz), not /clock: a 1 kHz subscription
        # costs the 2-core machine that the loop runs on about 15 % of a core.
        self.create_subscription(ControllerState, "/hybrid_controller/state", self._on_state, 10)

    def _on_state(self, msg: ControllerState) -> None:
        self.sim_time = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        # One client per service, kept: a client made just before its call can lose the
        # response while the server has not matched its response reader yet.
        client = self._service_clients.get(name)
        if client is None:
            client = self._service_clients[name] = self.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=60.0):
            raise RuntimeError(f"service {name} did not appear (see graph_logs/)")
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self, future, timeout_sec=timeout)
        if not future.done():
            raise RuntimeError(f"{name} did not answer within {timeout} s")
        result = future.result()
        if not result.success:
            raise RuntimeError(f"{name}: {result.message}")
        print(f"[demo] {name}: {result.message}", flush=True)
        return result

    def wait_sim(self, until: float, wall_limit: float = 300.0) -> None:
        end = time.monotonic() + wall_limit
        while self.sim_time < until:
            rclpy.spin_once(self, timeout_sec=0.05)
            if time.monotonic() > end:
                raise RuntimeError("sim time stopped advancing")


def main() -> int:
    out = Path(sys.argv[1]).resolve()
    rclpy.init()
    d = Driver()
    try:
        # Every step from a reset of its own (reset_start_pose): in lockstep the demo prints
        # the same table each time it runs.
        d.call(ResetScene, "/sim/reset_scene", ResetScene.Request(surface="sandpaper", start_pose="slide"))
        d.call(SetControlMode, "/hybrid_controller/set_mode",
               SetControlMode.Request(mode=ControllerState.MODE_GRAVITY_COMPENSATION))
        bag = out / "bags" / TASK
        d.call(StartRecording, "/recorder/start", StartRecording.Request(bag_path=str(bag)))
        # The scene reset to the slide's start, the sensor tared over the hold, then the demonstration.
        demo = d.call(RunDemonstration, "/sim/run_demonstration",
                      RunDemonstration.Request(task="slide", reset_start_pose="slide"))
        start = demo.start.sec + demo.start.nanosec * 1e-9
        end = start + demo.duration + 0.3
        d.wait_sim(end)
        d.call(StopRecording, "/recorder/stop", StopRecording.Request())
        # The demonstration's window: what the bag holds before it is the arm at rest while
        # the recorder started, and after it however long the stop took.
        d.call(LearnTask, "/dmp_server/learn", LearnTask.Request(bag_path=str(bag), task_name=TASK, overwrite=True,
                                                                 start_time=start, end_time=end))
        results = {}
        for frame in ("learned", "world"):
            # Each run starts where the demonstration did, as in the paper's protocol: the
            # server resets the scene to it, the arm rests, and the run starts.
            r = d.call(ExecuteTask, "/dmp_server/execute",
                       ExecuteTask.Request(task_name=TASK, frame_mode=frame, force_mode="ours", reset_start_pose="slide"),
                       timeout=600.0)
            results[frame] = r
    except RuntimeError as exc:
        print(f"[demo] FAILED: {exc}", file=sys.stderr, flush=True)
        return 1
    finally:
        d.destroy_node()
        rclpy.try_shutdown()
    rows = {f"{k} frame": {key: getattr(r.metrics, key) for key, _, _ in ROWS} for k, r in results.items()}
    table = metrics_table(rows, ROWS)
    print("\nSlide on sandpaper, executed from one demonstration:\n" + table, flush=True)
    plot = plot_runs({f"{k} frame": load_log(r.log_path) for k, r in results.items()}, out / "slide_sandpaper.png",
                     "slide on sandpaper: learned constraint frame vs world frame")
    learned, world = (results[k].metrics.position_error_rms for k in ("learned", "world"))
    report = out / "report.md"
    report.write_text(
        "# dmp_hfpc demo: slide on sandpaper\n\n"
        "One kinesthetic demonstration (the simulated demonstrator) was recorded into "
        f"`{(out / 'bags' / TASK).relative_to(out)}`, segmented and learned, then executed with the learned "
        "dynamic constraint frame and with force control along the world's z axis.\n\n"
        f"{table}\n\n"
        f"The learned frame's pose error is {world / max(learned, 1e-12):.1f} times smaller: on sandpaper the "
        "friction force pulls the tool back, the learned frame tilts into the motion and tracks that force "
        "with its one force axis, while the world frame must fight it with position control.\n\n"
        f"![pose error and forces]({plot.name})\n")
    print(f"\n[demo] report: {report}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
