"""Score per module from `mutmut results --all true`, against the allow-list.

usage: python scripts/mutation_report.py RESULTS ALLOWLIST [module ...]   (module: control.law, ...)

The allow-list holds one kept survivor per line, `<mutant name>  # <reason>`; a
line without a reason is an error.  Prints, per module, mutants, killed, kept and
the score (killed / mutants), the kept survivors with their reasons, then the diff of
every other survivor (`mutmut show`).  Exit 1
when a survivor is not allow-listed or a module scores under GOAL.
"""
from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

GOAL = 0.85
KILLED = {"killed", "timeout", "segfault", "caught by type check"}
# "no tests" and "suspicious" count against the score, as "survived" does.
SURVIVED = {"survived", "no tests", "suspicious"}


def module_of(mutant: str) -> str:
    """The module a mutant is in, as dmp_hfpc's subpackage.module: control.law for
    dmp_hfpc.control.law.x_command_at__mutmut_3."""
    return mutant.split(".", 1)[1].rsplit(".", 1)[0]


def read_allowlist(path: Path) -> dict[str, str]:
    kept = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        body = line.strip()
        if not body or body.startswith("#"):
            continue
        name, sep, reason = body.partition("#")
        if not sep or not reason.strip():
            raise SystemExit(f"{path}:{number}: a kept survivor needs a reason after '#': {body}")
        kept[name.strip()] = reason.strip()
    return kept


def main(argv: list[str]) -> int:
    results, allowlist, modules = Path(argv[0]), Path(argv[1]), argv[2:]
    kept = read_allowlist(allowlist) if allowlist.exists() else {}
    status: dict[str, str] = {}
    for line in results.read_text().splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep and name.startswith("dmp_hfpc."):
            status[name] = state
    if modules:
        status = {n: s for n, s in status.items() if module_of(n) in modules}
    per_module: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for name, state in status.items():
        per_module[module_of(name)].append((name, state))
    unchecked = sorted(n for n, s in status.items() if s not in KILLED | SURVIVED)
    if unchecked:
        print(f"{len(unchecked)} mutants were not checked (e.g. {unchecked[0]}: {status[unchecked[0]]})")
    failed = bool(unchecked)
    print(f"\n{'module':<26}{'mutants':>8}{'killed':>8}{'kept':>6}{'new':>6}{'score':>8}")
    survivors = []
    for module in sorted(per_module):
        if modules and module not in modules:
            continue
        rows = per_module[module]
        killed = sum(s in KILLED for _, s in rows)
        alive = [n for n, s in rows if s in SURVIVED]
        new = [n for n in alive if n not in kept]
        score = killed / len(rows)
        failed |= bool(new) or score < GOAL
        survivors += [(n, status[n]) for n in alive]
        print(f"{module:<26}{len(rows):>8}{killed:>8}{len(alive) - len(new):>6}{len(new):>6}{score:>8.1%}"
              + ("" if score >= GOAL else f"   < {GOAL:.0%}"))
    stale = sorted(set(kept) - {n for n, s in status.items() if s in SURVIVED}
                   - {n for n in kept if modules and module_of(n) not in modules})
    for name in stale:
        print(f"allow-listed but not surviving (remove it): {name}")
    for name, state in survivors:
        if name in kept:
            print(f"kept ({state}): {name}  # {kept[name]}")
    new = [name for name, _ in survivors if name not in kept]
    # The diffs of the survivors nobody has looked at yet (mutmut show takes ~1 s each).
    with ThreadPoolExecutor(max_workers=4) as pool:
        diffs = pool.map(lambda n: subprocess.run(["mutmut", "show", n], capture_output=True, text=True).stdout, new)
        for name, diff in zip(new, diffs):
            print(f"\nNOT allow-listed ({status[name]}):\n{diff.rstrip()}")
    print(f"\nmutation score goal {GOAL:.0%} per module: {'met' if not failed else 'NOT met'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
