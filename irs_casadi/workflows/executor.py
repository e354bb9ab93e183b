"""Where independent calls run: this process, a local process pool or a Dask cluster.

One home for the starts of a multistart run (``multistart.run_starts``) and the units of
a sweep (``sweeps.run_sweep``). Dask is the optional extra ``irs-casadi[dask]``.
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable, Sequence
from typing import Any

from irs_casadi.common import interrupt, vocabulary

#: the local Dask cluster (instead of a scheduler address)
LOCAL = "local"
#: how long to try reaching a Dask scheduler before giving up (s)
DASK_CONNECT_TIMEOUT_S = 10.0
#: how long a stopped pool worker may take to end before it is killed (s)
WORKER_STOP_GRACE_S = 2.0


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
    ordered : True: wait for the results in call order (Dask: ``map`` and ``gather``).
        False: take each result as it completes (Dask: ``submit`` and ``as_completed``).
    on_result : called with (call index, result) as each result arrives.

    Returns
    -------
    The results in call order. An exception of a call propagates. An interrupt
    (KeyboardInterrupt: Ctrl-C, or SIGTERM inside ``interrupt.catching_sigint``) or any
    other exception stops the work first: the pending calls are cancelled and the pool's
    running workers stopped (SIGTERM, then SIGKILL after ``WORKER_STOP_GRACE_S``), the
    Dask futures cancelled and a local cluster closed; nothing keeps running. Pool
    workers print nothing when stopped (``interrupt.init_pool_worker``).

    Raises
    ------
    ValueError : ``"dask: ..."`` naming the address when no scheduler answers there
        within ``DASK_CONNECT_TIMEOUT_S`` (before any call runs), or Dask is missing.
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
    pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=interrupt.init_pool_worker)
    try:
        futures = {pool.submit(interrupt.run_in_worker, fn, *args): i
                   for i, args in enumerate(calls)}
        done = futures if ordered else cf.as_completed(futures)
        for fut in done:
            take(futures[fut], fut.result())
    except BaseException as exc:
        _stop_pool(pool)
        if interrupt.interrupted() and not isinstance(exc, KeyboardInterrupt):
            # a signal to the whole process group also ends the workers: the pool may
            # report itself broken before this process's own interrupt is raised
            raise KeyboardInterrupt from exc
        raise
    pool.shutdown(wait=True)


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the pending calls and stop the running workers (none is left solving)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(WORKER_STOP_GRACE_S)
        if p.is_alive():
            p.kill()
            p.join(WORKER_STOP_GRACE_S)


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
        client = _connect(Client, address)
    futures: list[Any] = []
    try:
        if ordered:
            columns = [list(c) for c in zip(*calls, strict=True)]
            futures = client.map(fn, *columns, pure=False)
            for i, value in enumerate(client.gather(futures)):
                take(i, value)
        else:
            index = {client.submit(fn, *args, pure=False): i for i, args in enumerate(calls)}
            futures = list(index)
            for fut in as_completed(futures):
                take(index[fut], fut.result())
    except BaseException:
        client.cancel(futures)   # a scheduler elsewhere stops the calls too
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _connect(client_cls: Any, address: str) -> Any:
    """A Dask client of the scheduler at ``address``; ValueError naming it otherwise."""
    try:
        return client_cls(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"dask: no Dask scheduler answers at {address!r} within "
                         f"{DASK_CONNECT_TIMEOUT_S:g} s ({reason})") from None
