"""Trials in worker processes, or on a Dask cluster, compute what they compute here: a
sweep with --workers 2, or on a local cluster of two worker processes, equals the serial
one, trial for trial and bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from dmp_hfpc.experiments.catalogue import EXPERIMENTS, Experiment
from dmp_hfpc.experiments.runner import Runner
from dmp_hfpc.experiments.sweep import ClusterError, run_experiments


@pytest.fixture(scope="module")
def small_grid():
    """The high table's two shortest conditions, seeds 0-1 (seed 1 perturbs the scene and
    the noise), and their serial sweep."""
    high = EXPERIMENTS["high_table"]
    experiments = [Experiment("small", "a small grid", high.setups,
                              tuple(c for c in high.conditions if c.label in ("ours tau=4", "pi_ies tau=4")))]
    return experiments, run_experiments(experiments, seeds=2, runner=Runner(), workers=1, progress=False)


def _assert_same_sweep(serial, other):
    for a, b in zip(serial, other, strict=True):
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


def test_two_workers_give_the_serial_sweep(small_grid):
    experiments, serial = small_grid
    _assert_same_sweep(serial, run_experiments(experiments, seeds=2, runner=Runner(), workers=2, progress=False))


def test_a_local_dask_cluster_gives_the_serial_sweep(small_grid):
    from distributed import LocalCluster          # the cluster extra (scripts/setup.sh --with-cluster)

    experiments, serial = small_grid
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_cluster = run_experiments(experiments, seeds=2, runner=Runner(), progress=False,
                                     cluster=cluster.scheduler_address)
    _assert_same_sweep(serial, on_cluster)


def test_a_cluster_that_is_not_there_is_named():
    with pytest.raises(ClusterError, match=r"no Dask scheduler answered at 'tcp://127.0.0.1:9'"):
        run_experiments([EXPERIMENTS["low_table"]], seeds=1, runner=Runner(), progress=False,
                        cluster="tcp://127.0.0.1:9")
    with pytest.raises(ValueError, match="workers or a cluster, not both"):
        run_experiments([EXPERIMENTS["low_table"]], seeds=1, runner=Runner(), workers=2, progress=False,
                        cluster="tcp://127.0.0.1:9")


def test_workers_must_be_positive():
    with pytest.raises(ValueError, match="workers must be at least 1"):
        run_experiments([EXPERIMENTS["low_table"]], seeds=1, runner=Runner(), workers=0, progress=False)
