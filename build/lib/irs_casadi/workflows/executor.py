"""Where independent calls run: this process, a local process pool or a Dask cluster.

One home for the starts of a multistart run (``multistart.run_starts``) and the units of
a sweep (``sweeps.run_sweep``). Dask is the optional extra ``irs-casadi[dask]``.
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable, Sequence
from typing import Any

from irs_casadi.common import vocabulary

#: the local Dask cluster (instead of a scheduler address)
LOCAL = "local"


def check_executor(kind: str) -> None:
    """ValueError naming ``executor`` when ``kind`` is not one of ``EXECUTORS``."""
    if kind not in vocabulary.EXECUTORS:
        raise ValueError(f"executor: must be one of {vocabulary.EXECUTORS}, got {kind!r}")


def run_calls(fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], kind: str, *,
              workers: int, dask_workers: int, dask_address: str | None = None,
              ordered: bool = True,
              on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[fn(*args) for args in calls]``, run by the executor ``kind``.

    Parameters
    ----------
    fn : a module-level function (pickled by name for the pool and for Dask).
    calls : the argument tuples, one per call.
    kind : "serial" (this process, in order), "process" (a local pool of ``workers``
        processes) or "dask" (``dask_address``: a scheduler address, or None / "local"
        for a ``LocalCluster`` of ``dask_workers`` single-threaded processes, closed
        with its client at the end).
    ordered : True: wait for the results in call order (Dask: ``map`` and ``gather``;
        a Ctrl-C leaves the pool as its ``with`` block does, waiting for the running
        calls). False: take each result as it completes (Dask: ``submit`` and
        ``as_completed``); a Ctrl-C cancels the pending calls and does not wait.
    on_result : called with (call index, result) as each result arrives.

    Returns
    -------
    The results in call order. An exception of a call propagates.
    """
    check_executor(kind)
    results: list[Any] = [None] * len(calls)

    def take(i: int, value: Any) -> None:
        results[i] = value
        if on_result is not None:
            on_result(i, value)

    if kind == vocabulary.EXECUTOR_SERIAL:
        for i, args in enumerate(calls):
            take(i, fn(*args))
    elif kind == vocabulary.EXECUTOR_PROCESS:
        _run_pool(fn, calls, workers, ordered, take)
    else:
        _run_dask(fn, calls, dask_workers, dask_address or LOCAL, ordered, take)
    return results


def _run_pool(fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], workers: int,
              ordered: bool, take: Callable[[int, Any], None]) -> None:
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
        if ordered:
            for fut, i in futures.items():
                take(i, fut.result())
            return
        try:
            for fut in cf.as_completed(futures):
                take(futures[fut], fut.result())
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], workers: int,
              address: str, ordered: bool, take: Callable[[int, Any], None]) -> None:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise ValueError("dask: not installed; pip install 'irs-casadi[dask]'") from exc
    cluster = None
    if address == LOCAL:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(address)
    try:
        if ordered:
            columns = [list(c) for c in zip(*calls, strict=True)]
            for i, value in enumerate(client.gather(client.map(fn, *columns, pure=False))):
                take(i, value)
        else:
            futures = {client.submit(fn, *args, pure=False): i
                       for i, args in enumerate(calls)}
            for fut in as_completed(list(futures)):
                take(futures[fut], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
