#!/usr/bin/env bash
# Set everything up and run the main demo: record a sandpaper slide, learn it,
# execute it with the learned constraint frame and with the world frame.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" || exit 1
cat >&2 <<'MSG'
demo.sh: the main demo is NOT available yet.
  It needs the simulator bridge, the hybrid controller and the DMP server nodes,
  which have not been built (see the open issues). The workspace is set up:
  `source scripts/env.sh` and see README.md for what runs today.
MSG
exit 3
