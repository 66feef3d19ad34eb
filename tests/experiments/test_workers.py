"""Trials in worker processes compute what they compute here: a sweep with --workers 2
equals the serial one, trial for trial and bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.experiments.catalogue import EXPERIMENTS, Experiment
from dmp_hfpc.experiments.runner import Runner
from dmp_hfpc.experiments.sweep import run_experiments


def test_two_workers_give_the_serial_sweep():
    # The high table's two shortest conditions; seed 1 perturbs the scene and the noise.
    high = EXPERIMENTS["high_table"]
    experiments = [Experiment("small", "a small grid", high.setups,
                              tuple(c for c in high.conditions if c.label in ("ours tau=4", "pi_ies tau=4")))]
    serial = run_experiments(experiments, seeds=2, runner=Runner(), workers=1, progress=False)
    parallel = run_experiments(experiments, seeds=2, runner=Runner(), workers=2, progress=False)
    for a, b in zip(serial, parallel):
        assert [(t.setup, t.condition, t.seed) for t in a.trials] == [(t.setup, t.condition, t.seed) for t in b.trials]
        assert len(a.trials) == 4
        for x, y in zip(a.trials, b.trials):
            assert (x.status, x.message) == (y.status, y.message)
            assert x.metrics.keys() == y.metrics.keys()
            for k in x.metrics:
                np.testing.assert_array_equal(x.metrics[k], y.metrics[k], err_msg=k)
            assert x.log.keys() == y.log.keys()
            for k in x.log:
                np.testing.assert_array_equal(x.log[k], y.log[k], err_msg=k)


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="workers must be at least 1"):
        run_experiments([EXPERIMENTS["low_table"]], seeds=1, runner=Runner(), workers=0, progress=False)
