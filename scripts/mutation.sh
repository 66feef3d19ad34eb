#!/usr/bin/env bash
# Mutation score of the core against its unit tests (mutmut, pinned in constraints.txt).
# Not part of CI: the whole run takes about 15 minutes on 2 cores.
#
#   bash scripts/mutation.sh                  # every module in pyproject's [tool.mutmut]
#   bash scripts/mutation.sh control/law control/supervisor   # only these modules (src/dmp_hfpc/<layer>/<name>.py)
#
# It mutates a copy of the working tree (tracked and untracked, not ignored files) in
# a temporary folder, so the tree itself is never touched, then prints the score per
# module and every surviving mutant with its diff.  Survivors listed with a reason in
# tests/mutation_allowlist.txt are reported as kept; any other survivor, or a module
# under 85 % killed, makes the script exit 1.  MUTATION_KEEP=1 keeps the copy.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh" >/dev/null || { echo "mutation.sh: setup failed (run scripts/setup.sh to see why)" >&2; exit 1; }
source "$ROOT/scripts/env.sh"
WORK="$(mktemp -d -t dmp_hfpc_mutation.XXXXXX)"
[ -n "${MUTATION_KEEP:-}" ] || trap 'rm -rf "$WORK"' EXIT
(cd "$ROOT" && git ls-files -z --cached --others --exclude-standard | xargs -0 -I{} sh -c 'test -e "{}" && printf "%s\0" "{}"' \
  | tar --null -cf - -T -) | tar -xf - -C "$WORK"
cd "$WORK"
patterns=()
modules=()
for module in "$@"; do
  module="${module//.//}"                 # control.law or control/law
  [ -f "src/dmp_hfpc/$module.py" ] || { echo "mutation.sh: no module src/dmp_hfpc/$module.py" >&2; exit 2; }
  patterns+=("dmp_hfpc.${module//\//.}.*")
  modules+=("${module//\//.}")
done
echo "mutation.sh: mutating in $WORK"
SECONDS=0
mutmut run "${patterns[@]}" > mutmut.log 2>&1 || { tail -40 mutmut.log >&2; echo "mutation.sh: mutmut run failed" >&2; exit 1; }
echo "mutation.sh: mutmut ran in ${SECONDS} s"
mutmut results --all true > results.txt
python "$ROOT/scripts/mutation_report.py" results.txt "$ROOT/tests/mutation_allowlist.txt" "${modules[@]}"
