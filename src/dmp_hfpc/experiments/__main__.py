"""python -m dmp_hfpc.experiments [--seeds N] [--only NAME ...] [--out DIR] [--workers N] [--setpoint-rate HZ]
[--evaluation E]"""
from __future__ import annotations

import argparse
import sys

from ..control import SETPOINT_EVALUATIONS
from .catalogue import EXPERIMENTS
from .report_writer import write_report
from .runner import Runner
from .sweep import run_experiments

SEEDS = 10       # per condition: the mean's 95 % interval is then +-0.72 std (t 2.26 / sqrt 10)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dmp_hfpc.experiments",
                                     description="Reproduce the paper's experiments and write a report.")
    parser.add_argument("--seeds", type=int, default=SEEDS, help="runs per condition (seed 0 is nominal)")
    parser.add_argument("--only", nargs="*", default=None, help=f"experiments to run, of {sorted(EXPERIMENTS)}")
    parser.add_argument("--out", default="report", help="folder for report.md and the figures")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes that run trials (e.g. the machine's cores); the results are --workers 1's")
    parser.add_argument("--setpoint-rate", type=float, default=None,
                        help="setpoints per second of sim time (default: config/dmp_server.yaml's)")
    parser.add_argument("--evaluation", choices=SETPOINT_EVALUATIONS, default=None,
                        help="the setpoint between setpoints (default: config/controller.yaml's)")
    args = parser.parse_args(argv)
    names = args.only or list(EXPERIMENTS)
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        parser.error(f"unknown experiment(s) {unknown}; known: {sorted(EXPERIMENTS)}")
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    try:
        runner = Runner(setpoint_rate=args.setpoint_rate, evaluation=args.evaluation)
    except ValueError as exc:
        parser.error(str(exc))
    sweeps = run_experiments([EXPERIMENTS[n] for n in names], args.seeds, runner, args.workers)
    path = write_report(sweeps, args.out, args.seeds, f"Setpoints at {runner.setpoint_rate:g} Hz of sim time, "
                        f"evaluated by the 1 kHz controller with {runner.evaluation!r}")
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
