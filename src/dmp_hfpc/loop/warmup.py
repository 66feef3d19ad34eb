"""The numba warm-up: compile (or load from numba's cache) every compiled part of the
loop before a 1 kHz process starts, so that no tick pays for a compilation.  Run by
scripts/setup.sh: `python -m dmp_hfpc.loop.warmup`."""
from __future__ import annotations

import sys
import time

from dmp_hfpc.control.kernel import compile_kernel


def warm_up() -> float:
    """The law, and the loop's smaller compiled helpers (compiled when their modules are
    imported: the F/T sensor's, the noise's, the contact model's, the world's, the
    supervisor's, the run's); the seconds it took."""
    start = time.perf_counter()
    compile_kernel()
    from dmp_hfpc.control import supervisor  # noqa: F401  (their imports compile the helpers)
    from dmp_hfpc.execution import run  # noqa: F401
    from dmp_hfpc.sim import sensor_noise, world  # noqa: F401
    return time.perf_counter() - start


if __name__ == "__main__":
    print(f"dmp_hfpc.loop.warmup: compiled in {warm_up():.1f} s", file=sys.stderr)
