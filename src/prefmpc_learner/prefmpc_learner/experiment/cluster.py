"""Where a sweep's tasks run: a Dask distributed client, of an embedded `LocalCluster` sized from
``--jobs`` ("local") or of a running cluster's scheduler (an address, ``tcp://host:8786``).

The local cluster has ``jobs`` single-threaded workers: worker processes ("spawn": JAX is not
fork-safe) with the experiment's thread settings (`_procenv.THREAD_ENV`), or for ``jobs == 1``
one worker thread in this process (as ``--jobs 1`` always ran). Its scheduler gives a worker
one task at a time (``worker-saturation`` 1.0), so a worker holds one loop's working set, and
it listens on the loopback interface only, without a dashboard. A cluster of one's own gets the
thread settings by a worker plugin (`tasks.WorkerSetup`), and its workers are checked to run
the driver's code (`tasks.versions`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from prefmpc_learner.experiment import _procenv
from prefmpc_learner.experiment.tasks import WorkerSetup, version_difference, versions

__all__ = ["LOCAL", "SchedulerError", "check_workers", "open_client"]

LOCAL = "local"
"""``--scheduler`` of the embedded cluster."""


class SchedulerError(RuntimeError):
    """The sweep cannot run there: the scheduler is unreachable, has no worker, or a worker
    runs other code than the driver."""


def _local_cluster(jobs: int) -> Any:
    import dask
    from distributed import LocalCluster

    # a dying worker's log lines are the driver's to report (it names the loop that failed)
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    # one worker: a thread of this process, reached in-process; else worker processes with
    # their thread settings, reached by TCP on the loopback interface
    where: dict[str, Any] = {"processes": False, "worker_dashboard_address": "127.0.0.1:0"}
    if jobs > 1:
        where = {"processes": True, "host": "127.0.0.1", "env": dict(_procenv.THREAD_ENV)}
    # no dashboard; the health and metrics pages on free loopback ports
    http = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}
    with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
        return LocalCluster(n_workers=jobs, threads_per_worker=1, scheduler_kwargs=http, **where)


def _remote_client(address: str, timeout: float) -> Any:
    from distributed import Client

    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(
            f"cannot reach a Dask scheduler at {address!r} within {timeout:g} s ({exc}); start "
            "one with `dask scheduler` and its workers with `dask worker ADDRESS` "
            "(docs/sweeps.md)"
        ) from None
    client.register_plugin(WorkerSetup())
    return client


@contextmanager
def open_client(scheduler: str, jobs: int | None, timeout: float) -> Iterator[Any]:
    """A client of the sweep's cluster with at least one checked worker; closed on exit.

    Args:
        scheduler: `LOCAL` or a scheduler address.
        jobs: workers of the local cluster (default ``os.cpu_count()``); None with an address
            (the cluster's workers are its own).
        timeout: seconds to reach the scheduler and to see its first worker.

    Raises:
        SchedulerError: unreachable, no worker within ``timeout``, or a mismatched worker.
    """
    from distributed import Client

    if scheduler == LOCAL:
        cluster = _local_cluster(max(1, int(jobs or os.cpu_count() or 1)))
        client = Client(cluster)
    elif jobs is not None:
        raise SchedulerError("--jobs sizes the local cluster; with --scheduler ADDRESS the "
                             "cluster's own workers run the loops")  # fmt: skip
    else:
        cluster, client = None, _remote_client(scheduler, timeout)
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise SchedulerError(
                f"the Dask scheduler at {scheduler} has no worker after {timeout:g} s; start "
                "some with `dask worker ADDRESS`, or give --scheduler-timeout more time"
            ) from None
        check_workers(client)
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def check_workers(client: Any) -> None:
    """Refuse a cluster with a worker that runs other code than this process (`SchedulerError`);
    a worker that joins later refuses its tasks itself (`tasks.run_task`)."""
    mine = versions()
    for address, theirs in client.run(versions).items():
        diff = version_difference(mine, theirs)
        if diff:
            raise SchedulerError(
                f"the worker at {address} runs other code than this driver (driver/worker: "
                f"{diff}); start the workers from the driver's environment"
            )
