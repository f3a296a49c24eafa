"""Connecting to Dask: an existing scheduler, or a local cluster of worker processes.

``--scheduler ADDRESS`` sends the tasks to a running ``dask scheduler`` (started by hand, over SSH,
by ``dask-jobqueue`` on Slurm/PBS, by the Kubernetes operator...). ``--workers N`` starts a local
cluster of ``N`` processes with one thread each: Dr.Jit keeps one backend per process and runs its
own thread pool inside it, so processes, not threads, are the unit of parallel work.
"""

from __future__ import annotations

import contextlib
import logging

CONNECT_TIMEOUT_S = 20


class ClusterError(RuntimeError):
    """The scheduler cannot be reached or the local cluster cannot start; the message says which."""


@contextlib.contextmanager
def connect(scheduler: str | None, workers: int | None):
    """A ``distributed.Client`` for the block: to ``scheduler``, else to a new local cluster of
    ``workers`` processes (closed afterwards)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:
        raise ClusterError(f"distributed rendering needs Dask: pip install 'dask[distributed]' ({e})") from None
    cluster = None
    try:
        if scheduler is not None:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        else:
            cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=":0", silence_logs=logging.CRITICAL)
            client = Client(cluster)
    except OSError as e:
        where = f"the scheduler at {scheduler}" if scheduler else "a local cluster"
        raise ClusterError(f"cannot connect to {where}: {e}") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dashboard(client) -> str | None:
    """The address of Dask's dashboard, when the scheduler runs one (it needs ``bokeh``)."""
    try:
        services = client.scheduler_info().get("services", {})
    except OSError:
        return None
    return client.dashboard_link if "dashboard" in services else None
