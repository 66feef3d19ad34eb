#!/usr/bin/env bash
# Start the live view (dmp_hfpc_viz foxglove) with its parameters from config/viz.yaml:
# a Foxglove WebSocket server on ws://localhost:8765.  Extra arguments are passed on.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec ros2 run dmp_hfpc_viz foxglove --ros-args --params-file "$ROOT/config/viz.yaml" "$@"
