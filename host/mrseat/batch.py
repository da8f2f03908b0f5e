"""The one executor of all batch work (Pareto fronts, fits, envelopes, tuning): Dask distributed.

    with executor(workers=2) as batch:          # a LocalCluster of 2 processes on this machine, nothing to start
        results = batch.map(solve_one, items)   # in the order of items
    with executor(scheduler="tcp://HOST:8786") as batch: ...   # the same job on an existing cluster

workers=1 without a scheduler runs in this process (no cluster to start: the quick path for tests and small jobs).
A task must be a module-level function of picklable arguments that depends on nothing but them, so its result is
the same on any worker; results come back in the order of the items, so a batch's output never depends on the
worker count, the scheduler or how the caller chunked it. Every task runs with one BLAS thread, in this process as
on a Dask worker (distributed.nanny.pre-spawn-environ sets OPENBLAS_NUM_THREADS=1 and the like): a BLAS reduction's
order, and so its last bits, depends on its thread count (measured: a design front's F_MR differed in the 15th digit
between 1 and 2 workers until the in-process run was limited too). Dask reruns the tasks of a worker that dies (up to
`allowed-failures` times), so a lost worker loses no result.
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

MAX_LOCAL_WORKERS = 64


class BatchError(RuntimeError):
    """The executor could not start: the cluster at the scheduler address cannot be reached (the CLI: exit 3)."""


class SchedulerAddressError(BatchError, ValueError):
    """A scheduler address that is not one (the CLI: exit 2, naming --scheduler)."""


@dataclass
class Batch:
    """A started executor: `map` runs a function over items and returns its results in order."""

    workers: int
    scheduler: str | None
    client: Any = field(default=None, repr=False)

    def map(self, fn: Callable[..., Any], items: Iterable[Any], *extra: Iterable[Any]) -> list[Any]:
        columns = [list(items), *(list(e) for e in extra)]
        if self.client is None:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=1):  # as on a Dask worker: see the module docstring
                return [fn(*args) for args in zip(*columns, strict=True)]
        futures = self.client.map(fn, *columns, pure=False)
        return list(self.client.gather(futures))

    @property
    def address(self) -> str | None:
        return None if self.client is None else str(self.client.scheduler.address)


def check_workers(workers: int) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_LOCAL_WORKERS:
        raise ValueError(f"workers {workers!r}: expected an integer in [1, {MAX_LOCAL_WORKERS}]")
    return workers


@contextlib.contextmanager
def executor(workers: int = 1, scheduler: str | None = None) -> Iterator[Batch]:
    """A Batch: in this process (workers=1, no scheduler), a LocalCluster of `workers` processes on 127.0.0.1, or
    a client of the scheduler at `scheduler` (tcp://HOST:PORT; its workers, not `workers`, do the work)."""
    check_workers(workers)
    if scheduler is None and workers == 1:
        yield Batch(1, None)
        return
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
            raise SchedulerAddressError(f"--scheduler {scheduler!r}: expected an address such as tcp://127.0.0.1:8786")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"--scheduler {scheduler}: cannot connect ({exc}); is a scheduler running there?") from None
        try:
            n = len(client.scheduler_info().get("workers", {}))
            yield Batch(max(n, 1), scheduler, client)
        finally:
            client.close()
        return
    # processes, one thread each: the physics holds the GIL; loopback only, the dashboard on a free loopback port
    # (dashboard_address=None still takes the default :8787, and two clusters at once would fight over it)
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=50) as cluster, Client(cluster) as client:
        yield Batch(workers, None, client)


def chunks(items: Sequence[Any], size: int) -> list[Sequence[Any]]:
    """items cut into consecutive pieces of at most `size` (the last may be shorter)."""
    if size < 1:
        raise ValueError(f"chunk size {size!r}: expected >= 1")
    return [items[i:i + size] for i in range(0, len(items), size)] if items else []


def default_chunk(n_items: int, workers: int, per_worker: int = 4) -> int:
    """A chunk size giving each worker a few chunks (so a slow chunk does not idle the others)."""
    return max(1, math.ceil(n_items / (workers * per_worker)))
