#!/usr/bin/env bash
# Start the dmp_server node (dmp_hfpc_learning) with its parameters from config/dmp_server.yaml.
# Extra arguments are passed on, e.g. -p name:=value after --ros-args is implied.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec ros2 run dmp_hfpc_learning dmp_server --ros-args --params-file "$ROOT/config/dmp_server.yaml" -p use_sim_time:=false "$@"
