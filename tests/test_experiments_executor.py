"""The executors give the same ordered results, locally and on a Dask cluster."""

import pytest

from cablehaptics.errors import ConfigurationError
from cablehaptics.experiments.executor import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)


def _square(x):
    return x * x


def test_process_and_serial_executors_agree_in_order():
    tasks = list(range(7))
    expected = [x * x for x in tasks]
    assert SerialExecutor().map(_square, tasks) == expected
    with ProcessExecutor(2) as pool:
        assert pool.map(_square, tasks) == expected
        assert pool.map(_square, []) == []


def test_dask_executor_on_local_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, processes=False, dashboard_address=None
    ) as cluster, DaskExecutor(cluster.scheduler_address) as ex:
        assert ex.map(_square, [3, 1, 2]) == [9, 1, 4]
        assert ex.name.startswith("dask(")


def test_bad_executor_arguments():
    with pytest.raises(ConfigurationError, match="workers = 0"):
        ProcessExecutor(0)
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor()
    assert make_executor(None, 1).name == "process(1)"
