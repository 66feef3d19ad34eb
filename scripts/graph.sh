#!/usr/bin/env bash
# Bring up the whole graph: simulator bridge, hybrid controller, DMP server and
# recorder.  By default the first three are one process (scripts/loop.sh, the 1 kHz
# loop composed: dmp_hfpc_bringup/loop.py says why) and the recorder a second; with
# --separate each node is its own process, from its scripts/<node>.sh.  Runs in the
# current directory (bags/, tasks/ and logs/ are created there).  Ctrl-C or SIGTERM
# stops every node (with SIGTERM, which rclpy handles: a backgrounded script ignores
# SIGINT); a process that dies takes the others down.  Extra arguments go to the
# simulator (e.g. -p surface:=sandpaper -p mode:=realtime); -p robot:=NAME (an arm in
# config/robots) goes to every node.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SEPARATE=0
if [ "${1:-}" = "--separate" ]; then SEPARATE=1; shift; fi
LOGS="${DMP_HFPC_GRAPH_LOGS:-graph_logs}"
mkdir -p "$LOGS"
pids=()
stopping=0
stop() {
    stopping=1
    trap - INT TERM EXIT
    for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
    for _ in $(seq 50); do
        alive=0
        for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
        [ "$alive" = 0 ] && break
        sleep 0.1
    done
    for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
    wait 2>/dev/null
    echo "[graph] stopped"
}
trap stop INT TERM EXIT
# In realtime the simulator does not wait for anyone, so neither does the controller.
controller_args=()
case " $* " in *" mode:=realtime "*) controller_args=(-p sync_setpoints:=false) ;; esac
# The arm (-p robot:=NAME, a description in config/robots) is every node's; separate,
# the controller's process is a 1 kHz loop too: it gets the same SCHED_FIFO priority.
robot_args=()
previous=""
for arg in "$@"; do
    case "$previous $arg" in
        "-p robot:="*) robot_args=(-p "$arg") ;;
        "-p realtime_priority:="*) [ "$SEPARATE" = 1 ] && controller_args+=(-p "$arg") ;;
    esac
    previous="$arg"
done
if [ "$SEPARATE" = 1 ]; then
    "$ROOT/scripts/sim.sh" "$@" >"$LOGS/sim.log" 2>&1 & pids+=($!)
    "$ROOT/scripts/controller.sh" "${controller_args[@]+"${controller_args[@]}"}" "${robot_args[@]+"${robot_args[@]}"}" \
        >"$LOGS/controller.log" 2>&1 & pids+=($!)
    "$ROOT/scripts/dmp_server.sh" "${robot_args[@]+"${robot_args[@]}"}" >"$LOGS/dmp_server.log" 2>&1 & pids+=($!)
    "$ROOT/scripts/recorder.sh" "${robot_args[@]+"${robot_args[@]}"}" >"$LOGS/recorder.log" 2>&1 & pids+=($!)
    echo "[graph] up: sim ${pids[0]}, controller ${pids[1]}, dmp_server ${pids[2]}, recorder ${pids[3]}; logs in $LOGS"
else
    "$ROOT/scripts/loop.sh" "$@" "${controller_args[@]}" >"$LOGS/loop.log" 2>&1 & pids+=($!)
    "$ROOT/scripts/recorder.sh" "${robot_args[@]+"${robot_args[@]}"}" >"$LOGS/recorder.log" 2>&1 & pids+=($!)
    echo "[graph] up: loop (sim, controller, dmp_server) ${pids[0]}, recorder ${pids[1]}; logs in $LOGS"
fi
wait -n "${pids[@]}"
[ "$stopping" = 0 ] && echo "[graph] a node exited; stopping the others" >&2
exit 0
