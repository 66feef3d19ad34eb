#!/usr/bin/env bash
# Start the 1 kHz loop in one process (dmp_hfpc_bringup loop): the sim_bridge, the
# hybrid_controller and the dmp_server nodes, with their parameters from config/.
# Extra arguments are passed on, e.g. -p mode:=realtime (a name that only one of
# the three nodes declares; see dmp_hfpc_bringup/loop.py).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec ros2 run dmp_hfpc_bringup loop --ros-args --params-file "$ROOT/config/sim.yaml" \
    --params-file "$ROOT/config/controller.yaml" --params-file "$ROOT/config/dmp_server.yaml" \
    -p use_sim_time:=false "$@"
