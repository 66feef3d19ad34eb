#!/usr/bin/env bash
# Start the hybrid_controller node (dmp_hfpc_control) with its parameters from config/controller.yaml.
# Extra arguments are passed on, e.g. -p name:=value after --ros-args is implied.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec ros2 run dmp_hfpc_control hybrid_controller --ros-args --params-file "$ROOT/config/controller.yaml" -p use_sim_time:=false "$@"
