"""Command-flood benchmark: what a rogue HybridCommand publisher costs the separate
hybrid controller.  Asserts nothing.

The separate graph (simulator, controller, DMP server) in --mode (realtime: the
simulator at 1 kHz of wall time; lockstep: as fast as the loop goes).  Three phases of
--seconds each, with the controller
1. in hold mode, no flood;
2. in hold mode, flooded at --rate Hz with commands 10 m away (run_id 0);
3. in hybrid mode for a run id (as an execute sets it, with no setpoints: the arm
   held), flooded the same way: the commands reach the controller and are dropped.
For each it prints the controller's CPU (user + system, % of a core), the simulator's
real-time factor, and how many commands the flood sent; then what the controller
logged of the dropped ones.

usage (repository root, after source scripts/env.sh):
    python -m benchmarks.bench_flood [--mode realtime|lockstep] [--rate 5000] [--seconds 10]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.bench_graph import Probe, cpu_seconds, graph

ROOT = Path(__file__).resolve().parents[1]
FLOOD = ROOT / "tests" / "graph" / "helpers" / "flood_commands.py"


def measure(probe: Probe, pids: dict, seconds: float) -> tuple[float, float]:
    """(controller CPU % of a core, the simulator's real-time factor) over `seconds`."""
    a = probe.mark(pids)
    time.sleep(seconds)
    b = probe.mark(pids)
    wall = b["wall"] - a["wall"]
    return (100 * (b["cpu"]["controller"] - a["cpu"]["controller"]) / wall,
            (b["sim"] - a["sim"]) / wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", default="realtime", choices=["realtime", "lockstep"])
    parser.add_argument("--rate", type=float, default=5000.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    import rclpy

    from dmp_hfpc_msgs.msg import ControllerState
    from dmp_hfpc_msgs.srv import SetControlMode
    work = Path(tempfile.mkdtemp(prefix="bench_flood_"))
    rclpy.init()
    probe = Probe()
    rows = []
    try:
        with graph(work, args.mode, topology="separate") as pids:
            probe.call(SetControlMode, "/hybrid_controller/set_mode", SetControlMode.Request(mode=ControllerState.MODE_HOLD))
            time.sleep(3.0)
            rows.append(("hold, no flood", *measure(probe, pids, args.seconds), 0))
            flood = subprocess.Popen([sys.executable, str(FLOOD), str(args.rate)], stdout=subprocess.PIPE, text=True)
            try:
                time.sleep(2.0)                                        # discovery
                rows.append((f"hold, flood at {args.rate:g} Hz", *measure(probe, pids, args.seconds), None))
                probe.call(SetControlMode, "/hybrid_controller/set_mode",
                           SetControlMode.Request(mode=ControllerState.MODE_HYBRID, run_id=12345))
                time.sleep(2.0)
                rows.append((f"hybrid (run 12345), flood at {args.rate:g} Hz", *measure(probe, pids, args.seconds),
                             None))
                probe.call(SetControlMode, "/hybrid_controller/set_mode",
                           SetControlMode.Request(mode=ControllerState.MODE_HOLD))
            finally:
                flood.terminate()
                sent = flood.communicate(timeout=30)[0].strip()
    finally:
        probe.close()
        rclpy.shutdown()
    print(f"command flood, separate graph, {args.mode}; flood {sent}")
    print(f"  {'phase':42s} {'controller CPU':>15s} {'real-time factor':>17s}")
    for name, cpu, rtf, _ in rows:
        print(f"  {name:42s} {cpu:13.1f} % {rtf:16.2f}x")
    print(f"  the flood's cost in hold: {rows[1][1] - rows[0][1]:+.1f} % of a core; "
          f"in hybrid, dropped unread: {rows[2][1] - rows[0][1]:+.1f} %")
    dropped = [line for line in (work / "controller.log").read_text().splitlines() if "dropped" in line]
    print(f"  the controller logged {len(dropped)} report(s) of dropped commands" +
          (f", the last: {dropped[-1].split(': ', 1)[-1]}" if dropped else ""))
    print(f"  (node logs in {work})")


if __name__ == "__main__":
    main()
