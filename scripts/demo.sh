#!/usr/bin/env bash
# Set everything up and run the main demo: bring up the graph in lockstep, record a
# kinesthetic slide on sandpaper, learn it, execute it with the learned constraint
# frame and with the world frame, print the comparison and write a report.
# Output folder: the first argument, or demo_output/<timestamp>.  No process is left
# running.  --realtime runs the graph in realtime mode (1 kHz of wall clock, as a real
# arm's driver would) instead of lockstep; --separate runs each node in its own
# process (default: the 1 kHz loop's three nodes composed in one, scripts/graph.sh).
# --foxglove also starts the live view (scripts/viz.sh): open the Foxglove app, connect
# to ws://localhost:8765 and import config/foxglove_layout.json; the view is recorded
# into OUTPUT_DIR/live_view.mcap, which the same layout opens afterwards.  --robot NAME
# runs it on another arm (a description in config/robots: panda, ur5; default baxter).
# In realtime mode the 1 kHz process asks for what the machine grants of SCHED_FIFO
# and polling idle CPUs (realtime_priority, cpu_dma_latency: dmp_hfpc_ros/scheduling.py).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
MODE=lockstep
TOPOLOGY=()
FOXGLOVE=0
ROBOT=()
ARGS=()
expect_robot=0
for arg in "$@"; do
    if [ "$expect_robot" = 1 ]; then ROBOT=(-p "robot:=$arg"); expect_robot=0; continue; fi
    case "$arg" in
        --robot) expect_robot=1 ;;
        --robot=*) ROBOT=(-p "robot:=${arg#--robot=}") ;;
        --realtime) MODE=realtime ;;
        --separate) TOPOLOGY=(--separate) ;;
        --foxglove) FOXGLOVE=1 ;;
        -*) echo "usage: demo.sh [--realtime] [--separate] [--foxglove] [--robot NAME] [OUTPUT_DIR]" >&2; exit 2 ;;
        *) ARGS+=("$arg") ;;
    esac
done
[ "$expect_robot" = 1 ] && { echo "demo.sh: --robot needs a name (config/robots/<name>.yaml)" >&2; exit 2; }
set -- "${ARGS[@]+"${ARGS[@]}"}"
bash "$ROOT/scripts/setup.sh" || exit 1
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
OUT="${1:-$ROOT/demo_output/$(date +%Y%m%d_%H%M%S)}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
cd "$OUT" || exit 1
export DMP_HFPC_GRAPH_LOGS="$OUT/graph_logs"
mkdir -p "$DMP_HFPC_GRAPH_LOGS"
SCHEDULING=()
if [ "$MODE" = realtime ]; then
    read -r -a SCHEDULING <<<"$(python -m dmp_hfpc_ros.scheduling)"
fi
echo "demo.sh: the graph in $MODE mode${TOPOLOGY[*]:+, one process per node}${SCHEDULING[*]:+ (${SCHEDULING[*]})}; output in $OUT"
"$ROOT/scripts/graph.sh" "${TOPOLOGY[@]+"${TOPOLOGY[@]}"}" -p surface:=sandpaper -p start_pose:=slide -p mode:="$MODE" "${ROBOT[@]+"${ROBOT[@]}"}" \
    "${SCHEDULING[@]+"${SCHEDULING[@]}"}" &
GRAPH=$!
VIEW=
if [ "$FOXGLOVE" = 1 ]; then
    rm -f "$OUT/live_view.mcap"
    "$ROOT/scripts/viz.sh" -p mcap_path:="$OUT/live_view.mcap" "${ROBOT[@]+"${ROBOT[@]}"}" >"$DMP_HFPC_GRAPH_LOGS/viz.log" 2>&1 &
    VIEW=$!
    echo "demo.sh: live view: open Foxglove, connect to ws://localhost:8765, import $ROOT/config/foxglove_layout.json"
fi
python "$ROOT/scripts/demo_pipeline.py" "$OUT"
status=$?
[ -n "$VIEW" ] && kill -TERM "$VIEW" 2>/dev/null && wait "$VIEW" 2>/dev/null
kill -TERM "$GRAPH" 2>/dev/null
wait "$GRAPH" 2>/dev/null
if [ "$status" -ne 0 ]; then
    echo "demo.sh: FAILED (node logs in $OUT/graph_logs/latest)" >&2
    exit "$status"
fi
echo "demo.sh: done; report in $OUT/report.md${VIEW:+; the live view recorded in $OUT/live_view.mcap}"
