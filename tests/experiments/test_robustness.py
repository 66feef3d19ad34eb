"""The robustness map on a small grid: the table where it was demonstrated and 3 cm
higher, tau 4 s, each method once.  The cells agree with the paper's high-table claims
(PI stops for safety, PI+IES and ours track, ours with the lower impact)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dmp_hfpc.experiments.robustness import failure, map_cells, map_experiment, plot_map, read_map
from dmp_hfpc.experiments.runner import Runner
from dmp_hfpc.experiments.sweep import run_experiments

OFFSETS, TAUS = (0.0, 0.03), (4.0,)


@pytest.fixture(scope="module")
def cells():
    sweep = run_experiments([map_experiment(OFFSETS, TAUS)], seeds=1, runner=Runner(), progress=False)[0]
    assert len(sweep.trials) == 6
    return map_cells(sweep, OFFSETS, TAUS)


def test_the_cells_follow_the_high_table_claims(cells):
    np.testing.assert_array_equal(cells.success["ours"], [[1.0], [1.0]])
    np.testing.assert_array_equal(cells.success["pi_ies"][1], [1.0])
    np.testing.assert_array_equal(cells.success["pi"][1], [0.0])                 # KI = 70 without IES: stopped
    assert cells.impact["ours"][1, 0] < cells.impact["pi_ies"][1, 0]
    assert read_map(cells).startswith("ours succeeds in 2 of 2 cells, at every tau for table offsets +0 cm, +3 cm")
    # Why PI fails there: the force limit's safety stop, in the cells and in the sentence.
    assert cells.failures["pi"][1, 0] == "S" and cells.failures["ours"][1, 0] == ""
    pi = read_map(cells).split("; PI ")[-1]
    assert pi.startswith("succeeds in no cell (failing cells: ") and "1 with a safety stop" in pi


def test_a_failure_says_why():
    done = {"time_to_contact": 1.0, "steady_state_force_error": 0.1}
    assert failure(SimpleNamespace(status="done", metrics=done)) == ""
    assert failure(SimpleNamespace(status="safety_stop", metrics=done)) == "S"
    assert failure(SimpleNamespace(status="timeout", metrics={**done, "time_to_contact": np.nan})) == "N"
    assert failure(SimpleNamespace(status="timeout", metrics=done)) == "E"
    assert failure(SimpleNamespace(status="done", metrics={**done, "steady_state_force_error": 0.3})) == "F"
    assert failure(SimpleNamespace(status="done", metrics={**done, "steady_state_force_error": np.nan})) == "F"


def test_the_map_is_drawn(cells, tmp_path):
    path = plot_map(cells, tmp_path / "map.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown method"):
        map_experiment(methods=("magic",))
