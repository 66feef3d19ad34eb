"""The nodes' garbage collector (dmp_hfpc_ros.spinning.GcPauses): no automatic run once a
node is up, so that no collection starts inside a 1 kHz tick; `collect` runs, between
ticks, the collection CPython's own schedule would have run, and reclaims cycles.
Each case runs in a fresh interpreter: the collector's state is the process's."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.graph


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_no_collection_runs_until_collect_is_called_and_then_cycles_are_reclaimed():
    out = _run("""
        import gc, weakref
        from dmp_hfpc_ros.spinning import GcPauses
        pauses = GcPauses()
        threshold = gc.get_threshold()[0]

        class Node:
            pass

        def cycle():
            a, b = Node(), Node()
            a.other, b.other = b, a
            return weakref.ref(a)

        refs = [cycle() for _ in range(3 * threshold)]
        alive_before = sum(r() is not None for r in refs)
        assert pauses.due()
        pauses.collect()
        print(threshold, alive_before, sum(r() is not None for r in refs), len(pauses.pauses), gc.isenabled())
    """)
    threshold, alive_before, alive_after, collections, enabled = out.split()
    # 3 x threshold cycles allocated: the automatic collector would have run twice or more.
    assert int(alive_before) == 3 * int(threshold)
    assert int(alive_after) == 0 and int(collections) == 1 and enabled == "False"


# Allocates survivors (lists, tracked) in bursts just past generation 0's threshold, and
# prints the generation of every collection that ran; `manual` calls GcPauses.collect
# after each burst, otherwise CPython's automatic collector runs as it allocates.
SCHEDULE = """
    import gc, sys
    from dmp_hfpc_ros.spinning import GcPauses
    manual = sys.argv[1] == "manual"
    if manual:
        pauses = GcPauses()
    else:
        gc.collect()
        gc.freeze()
        pauses = []
        gc.callbacks.append(lambda phase, info: phase == "stop" and pauses.append(info["generation"]))
    t0, t1, t2 = gc.get_threshold()
    keep = []
    for _ in range((t1 + 1) * 3):
        for _ in range(t0 + 2):
            keep.append([])
        if manual:
            pauses.collect()
    print(" ".join(str(g if isinstance(g, int) else g[0]) for g in (pauses if not manual else pauses.pauses)))
"""


def test_collect_runs_the_generations_cpythons_automatic_collector_runs():
    def generations(kind: str) -> list[int]:
        out = subprocess.run([sys.executable, "-c", textwrap.dedent(SCHEDULE), kind], capture_output=True,
                             text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        return [int(g) for g in out.stdout.split()]
    automatic, manual = generations("automatic"), generations("manual")
    assert 1 in automatic                      # the comparison reaches generation 1's schedule
    assert manual == automatic
