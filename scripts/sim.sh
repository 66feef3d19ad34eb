#!/usr/bin/env bash
# Start the sim_bridge node (dmp_hfpc_sim) with its parameters from config/sim.yaml.
# Extra arguments are passed on, e.g. -p name:=value after --ros-args is implied.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec ros2 run dmp_hfpc_sim sim_bridge --ros-args --params-file "$ROOT/config/sim.yaml" -p use_sim_time:=false "$@"
