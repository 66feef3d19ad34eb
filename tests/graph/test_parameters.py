"""Every node refuses, at start, a parameter outside its range: the process exits
non-zero and its output names the parameter, the value and the range (the schema's)."""
from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
WALL_LIMIT = 120            # s: a node's imports and start on a loaded CI core

CASES = [  # script, parameter, value as given, what the message shows of the value, the range
    ("sim", "table_height", "2.5", "2.5", "[0.3, 1.2]"),
    ("sim", "bias", "[0.1, 0.2]", "[0.1, 0.2]", "6 values"),
    ("controller", "max_tool_speed", "-0.5", "-0.5", "(0, inf]"),
    ("controller", "initial_mode", "flying", "'flying'", "one of gravity_compensation, hold, hybrid"),
    ("dmp_server", "setpoint_rate", "5000.0", "5000.0", "[1, 1000]"),
    ("recorder", "queue_depth", "0", "0", "[1, 1e+06]"),
    ("viz", "port", "70000", "70000", "[0, 65535]"),
    ("loop", "nice", "25", "25", "[-20, 19]"),
]


@pytest.mark.parametrize("script, name, value, shown, range_text", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_a_parameter_outside_its_range_stops_the_node_at_start(start_node, tmp_path, script, name, value, shown,
                                                                 range_text):
    node = start_node(["bash", str(ROOT / "scripts" / f"{script}.sh"), "-p", f"{name}:={value}"], script,
                      cwd=tmp_path)
    node.proc.wait(timeout=WALL_LIMIT)
    out = node.output()
    assert node.proc.returncode != 0, out
    assert f"parameter {name}" in out and shown in out and range_text in out, out[-3000:]
