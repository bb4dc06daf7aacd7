"""Fixtures shared by several test modules."""
from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(scope="session")
def dask_scheduler() -> Iterator[str]:
    """The address of a LocalCluster of one single-threaded worker process, started once per test
    process for the sweeps that only need some cluster (each LocalCluster start costs about 3 s of
    CPU per worker process: the nanny's and the worker's imports). The tests of the local cluster
    `excavator sweep` starts itself, and of a lost worker, make their own."""
    from distributed import Client, LocalCluster

    from cosim.sweep import _local_cluster

    with _local_cluster(LocalCluster, 1) as cluster:
        with Client(cluster) as client:
            client.wait_for_workers(1, timeout=60)
        yield cluster.scheduler_address
