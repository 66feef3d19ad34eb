#!/usr/bin/env bash
# Set everything up (scripts/setup.sh, with the cluster extra) and run the whole test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -k bag -x
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" --with-cluster || exit 1      # the cluster test needs the extra
source "$ROOT/scripts/env.sh"
cd "$ROOT"
python -m pytest -ra "$@"
rc=$?
if [ $rc = 5 ]; then echo "test.sh: pytest collected no tests; that is a failure" >&2; exit 1; fi
exit $rc
