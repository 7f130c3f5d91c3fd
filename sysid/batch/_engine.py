"""Where batch tasks run: an embedded Dask ``LocalCluster`` (default), an existing Dask cluster, or this process.

``client`` in :func:`sysid.batch.fit_many` and :func:`sysid.batch.monte_carlo` is one of

* ``None`` -- a ``distributed.LocalCluster`` with *workers* worker processes (default: the machine's cores), one
  thread each, bound to the loopback interface (``host="127.0.0.1"``) unless *host* says otherwise; it is closed
  when the batch ends;
* a scheduler address such as ``"tcp://host:8786"`` -- a ``distributed.Client`` connected to it, which must answer
  within *timeout* seconds; the workers must see the logs' paths and the output folder (a shared file system);
* a ``distributed.Client`` -- used as it is and left open;
* ``"serial"`` -- every task runs in this process, one after the other (debugging; the same results).

Each task is a pure function of its arguments (the log or data, the checked configuration), so where it runs does
not change what it computes.
"""
from __future__ import annotations

import contextlib
import logging
import os
from typing import Iterator

__all__ = ["open_client", "SchedulerUnreachable"]


class SchedulerUnreachable(ConnectionError):
    """The Dask scheduler named by the user did not answer in time."""


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _worker_environment() -> dict:
    """Dask settings of the embedded cluster's worker processes.

    Dask starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, so glibc returns freed memory to the system
    almost at once.  The estimators allocate and free many short-lived arrays; with that setting a worker ran the
    same fits about 1.5 times slower than this process (measured with ``scripts/bench/batch.py``'s recipe, one
    worker).  The embedded cluster therefore keeps glibc's default, unless the variable is set in the environment
    (then the user's value is used).
    """
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return {}
    return {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def _check_workers(workers) -> int:
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return int(workers)


@contextlib.contextmanager
def open_client(client=None, *, workers=None, timeout: float = 10.0, host: str = "127.0.0.1",
                say=None) -> Iterator[object]:
    """Yield the ``distributed.Client`` the tasks run on (``None`` for ``client="serial"``); see the module
    documentation.  *say* (a callable) receives one line about the cluster (its dashboard address when it has
    one)."""
    say = say or (lambda text: None)
    if isinstance(client, str) and client == "serial":
        if workers not in (None, 1):
            raise ValueError(f"workers={workers!r} cannot be used with client='serial' (one process)")
        yield None
        return
    import dask
    import distributed

    if isinstance(client, distributed.Client):
        if workers is not None:
            raise ValueError("workers applies to the embedded local cluster only, not to a client given by the caller")
        yield client
        return
    if isinstance(client, str):
        if workers is not None:
            raise ValueError("workers applies to the embedded local cluster only; a scheduler's workers are its own")
        if not (isinstance(timeout, (int, float)) and timeout > 0):
            raise ValueError(f"timeout must be a number of seconds > 0, got {timeout!r}")
        try:
            c = distributed.Client(client, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SchedulerUnreachable(f"Dask scheduler {client!r} did not answer within {timeout:g} s ({first})") \
                from None
        try:
            say(f"connected to the Dask scheduler {client} ({len(c.scheduler_info().get('workers', {}))} workers)")
            yield c
        finally:
            c.close()
        return
    if client is not None:
        raise TypeError(f"client must be None (a local cluster), a scheduler address, a distributed.Client or "
                        f"'serial', got {type(client).__name__}")
    n = _check_workers(workers)
    dashboard = _has_bokeh()
    # a free port on *host* for the scheduler's HTTP server (and its dashboard, which needs bokeh)
    with dask.config.set(_worker_environment()):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host=host,
                                           dashboard_address=f"{host}:0", silence_logs=logging.ERROR)
    try:
        c = distributed.Client(cluster, set_as_default=False)
        try:
            where = f"dashboard {c.dashboard_link}" if dashboard else "no dashboard (it needs the bokeh package)"
            say(f"local Dask cluster: {n} worker process{'es' if n != 1 else ''} on {host}, {where}")
            yield c
        finally:
            c.close()
    finally:
        cluster.close()
