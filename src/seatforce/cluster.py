"""Where parallel work runs: a local Dask cluster sized to the machine, or an
existing scheduler (``--scheduler tcp://host:port``).  Used by batches,
sensitivity studies and the windows of long recordings; Dask is imported
only here, when a cluster is asked for."""
from __future__ import annotations

import contextlib
import os

from .errors import TrialError


@contextlib.contextmanager
def dask_client(scheduler: str | None, *, workers: int | None = None):
    from dask.distributed import Client, LocalCluster
    if workers is not None and workers < 1:
        raise TrialError(f"--workers {workers}", "must be at least 1")
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, ValueError, TypeError) as exc:   # unreachable, or not an address Dask parses
            msg = " ".join(str(exc).split())[:200]
            raise TrialError(f"--scheduler {scheduler}", f"cannot reach the Dask scheduler: {msg}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # dashboard_address=None still binds the scheduler's HTTP routes to 8787 (and warns when another
    # cluster holds it): ":0" takes any free port
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=40) as cluster, Client(cluster) as client:
        yield client
