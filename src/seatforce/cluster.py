"""Where parallel work runs: a local Dask cluster sized to the machine, or an
existing scheduler (``--scheduler tcp://host:port``).  Used by batches,
sensitivity studies and the windows of long recordings; Dask is imported
only here, when a cluster is asked for.

An existing scheduler is probed before Dask is handed the address
(:func:`probe_scheduler`): a TCP connection within :data:`CONNECT_TIMEOUT_S`
and the scheduler's handshake (a Dask scheduler speaks first on every new
connection) within :data:`HANDSHAKE_TIMEOUT_S`.  Dask's own client waits for
that handshake without a deadline, so a port that accepts and says nothing (a
dashboard, any HTTP server) would hang it forever.
"""
from __future__ import annotations

import contextlib
import os

from .errors import TrialError

CONNECT_TIMEOUT_S = 5.0
"""How long a --scheduler address has to accept a TCP connection."""

HANDSHAKE_TIMEOUT_S = 5.0
"""How long a connected --scheduler has to send Dask's handshake."""

_HANDSHAKE_KEYS = (b"compression", b"pickle-protocol")
"""What the first message of a Dask scheduler carries (its handshake_info, msgpack)."""


def worker_cap() -> int:
    """The most local worker processes worth starting: one per core this
    process may run on (at least 2); more only wait on one another and each
    costs a Python process's memory."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(2, cores)


def _host_port(address: str) -> tuple[str, int]:
    """(host, port) of protocol://host:port (an IPv6 host in brackets)."""
    loc = address.split("://", 1)[-1].rstrip("/")
    host, _, port = loc.rpartition(":")
    return host.strip("[]"), int(port)


def _read_handshake(sock, deadline: float) -> bytes:
    """Bytes the peer sends first, until Dask's handshake keys are seen, the
    peer closes, or the deadline (time.monotonic) passes."""
    import time
    data = b""
    while not all(k in data for k in _HANDSHAKE_KEYS) and len(data) < 4096:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        sock.settimeout(left)
        try:
            chunk = sock.recv(4096)
        except (TimeoutError, OSError):
            break
        if not chunk:
            break
        data += chunk
    return data


def probe_scheduler(address: str, *, connect_s: float | None = None, handshake_s: float | None = None) -> None:
    """Refuse (TrialError, one line) an address that is no Dask scheduler
    within the deadlines (default :data:`CONNECT_TIMEOUT_S`,
    :data:`HANDSHAKE_TIMEOUT_S`): nothing listening, no answer, or an answer
    that is not Dask's handshake (tcp:// only; other protocols get the
    connection test)."""
    import socket
    import time

    connect_s = CONNECT_TIMEOUT_S if connect_s is None else connect_s
    handshake_s = HANDSHAKE_TIMEOUT_S if handshake_s is None else handshake_s
    label = f"--scheduler {address}"
    try:
        host, port = _host_port(address)
        sock = socket.create_connection((host, port), timeout=connect_s)
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else " ".join(str(exc).split())
        raise TrialError(label, f"cannot reach the Dask scheduler: {why or 'no connection'}") from None
    with sock:
        if not address.startswith("tcp://"):
            return
        data = _read_handshake(sock, time.monotonic() + handshake_s)
    if not all(k in data for k in _HANDSHAKE_KEYS):
        said = "said nothing" if not data else f"answered {data[:24]!r}"
        raise TrialError(label, f"is not a Dask scheduler: it accepted a connection but {said} within "
                         f"{handshake_s:g} s (a dashboard or another service? the scheduler's port is "
                         "usually 8786)")


@contextlib.contextmanager
def dask_client(scheduler: str | None, *, workers: int | None = None):
    """A Dask client on ``scheduler`` (probed first: :func:`probe_scheduler`)
    or on a local cluster of ``workers`` processes (default and cap:
    :func:`worker_cap`)."""
    if workers is not None and workers < 1:
        raise TrialError(f"--workers {workers}", "must be at least 1")
    if scheduler:
        probe_scheduler(scheduler)
        from dask.distributed import Client
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S + HANDSHAKE_TIMEOUT_S:g}s")
        except (OSError, ValueError, TypeError) as exc:   # unreachable, or not an address Dask parses
            msg = " ".join(str(exc).split())[:200]
            raise TrialError(f"--scheduler {scheduler}", f"cannot reach the Dask scheduler: {msg}") from None
        try:
            yield client
        finally:
            client.close()
        return
    from dask.distributed import Client, LocalCluster
    n = min(workers or os.cpu_count() or 1, worker_cap())
    # dashboard_address=None still binds the scheduler's HTTP routes to 8787 (and warns when another
    # cluster holds it): ":0" takes any free port
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=40) as cluster, Client(cluster) as client:
        yield client
