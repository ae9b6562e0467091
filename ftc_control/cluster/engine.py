"""Studies on Dask distributed: a local cluster or a running one, the same code for both.

:class:`Engine` opens a Dask ``Client``: with no scheduler address, on an in-process
``LocalCluster`` of ``workers`` single-threaded worker processes (one per core by default;
the closed loop holds the GIL, so processes, not threads; forked, after the closed loop's
kernels are loaded here); with one (``tcp://host:8786``),
on a running cluster (``dask scheduler`` and ``dask worker`` on other hosts, each with this
package installed at the same version). :meth:`Engine.map` runs a study's numbered runs
there, in batches, and hands each batch's results to the caller as it arrives.

A study is any picklable object with ``key`` (str) and ``run(index, cache) -> result``
(:class:`~ftc_control.core.tuning.sweep.Study`,
:class:`~ftc_control.core.tuning.montecarlo.MonteCarloStudy`); a run's result depends on its
index alone, so it may run anywhere, and run again.

Why batches, and how big. The scheduler spends a fraction of a millisecond on each task
(docs/sweeps.md measures it here), so runs of a few milliseconds, one per task, would make
it the bottleneck of a large cluster, and a million tasks at once would fill its memory.
So :meth:`map` keeps at most ``window`` (2 per worker thread) batches in flight, and sizes
each batch from the run times measured so far to take about ``task_seconds`` (1 s by
default), or longer on a large cluster so that it asks at most :data:`MAX_TASK_RATE` tasks
per second of the scheduler: the first wave is one run per task, and near the end batches
shrink so that every worker stays busy to the last run.

Nothing lost, nothing counted twice: a worker that dies takes its tasks with it; the
scheduler gives them to other workers (and so does :meth:`map` if the scheduler gives up on
one, ``KilledWorker``), and a batch's results come back once, as one piece; the caller gets
every index exactly once. Each worker keeps a small cache per study (a point's checked
scenario, a drawn plant) in this module, the only state here.
"""
from __future__ import annotations

import logging
import math
import os
import signal
import threading
import time
import uuid
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any, Callable, Iterable, MutableMapping, Protocol, Sequence

from ftc_control.errors import FtcClusterError, FtcParameterError

#: Seconds to wait for a scheduler before saying it does not answer.
CONNECT_TIMEOUT = 5.0
#: A study with no worker at all for this long is abandoned (s).
NO_WORKER_TIMEOUT = 60.0
#: Times a batch is submitted again after its task was lost with its worker.
RETRIES = 5
#: Tasks per second the engine plans to ask of the scheduler at most: a fifth of the
#: ~1,000/s that Dask's documentation gives (about 1 ms of overhead per task), so that a
#: large cluster's batches grow with it (docs/sweeps.md).
MAX_TASK_RATE = 200.0


class Runnable(Protocol):
    """What :meth:`Engine.map` runs: numbered runs, each a function of its index."""

    @property
    def key(self) -> str:  # pragma: no cover
        ...

    def run(self, index: int, cache: MutableMapping[Any, Any]) -> Any:  # pragma: no cover
        ...


class _Lru(OrderedDict):
    """A bounded cache: the oldest entry goes when a new one would exceed ``size``."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = size

    def __getitem__(self, key: Any) -> Any:
        value = super().__getitem__(key)
        self.move_to_end(key)
        return value

    def __setitem__(self, key: Any, value: Any) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > self.size:
            self.popitem(last=False)


#: Per worker process: study key -> its cache.
_CACHES: "OrderedDict[str, _Lru]" = OrderedDict()


def run_batch(study: Runnable, indices: Sequence[int]
              ) -> tuple[list[tuple[int, Any]], float, float]:
    """The task a worker runs: ``([(index, result), ...], seconds, CPU seconds)``."""
    cache = _CACHES.get(study.key)
    if cache is None:
        cache = _CACHES[study.key] = _Lru(512)
        while len(_CACHES) > 4:
            _CACHES.popitem(last=False)
    t0 = time.perf_counter()
    c0 = time.process_time()
    out = [(int(i), study.run(int(i), cache)) for i in indices]
    return out, time.perf_counter() - t0, time.process_time() - c0


def warm() -> bool:
    """Load the closed loop's kernels in this process (``client.run(warm)`` on every worker
    before timing one: a fresh worker spends a few seconds on imports and numba's cache)."""
    from ftc_control.core.simulation.closed_loop import simulate
    from ftc_control.core.simulation.scenario import load_scenario, scenario_path

    simulate(load_scenario(scenario_path("oftc1")), 0.05)
    return True


@dataclass
class MapStats:
    """What :meth:`Engine.map` did."""

    runs: int = 0
    tasks: int = 0
    resubmitted: int = 0
    compute_s: float = 0.0          #: the runs' own time, summed over the workers
    cpu_s: float = 0.0              #: the CPU time the workers spent on them
    wall_s: float = 0.0
    largest_batch: int = 0
    bytes_in: int = 0               #: pickled size of one task's study (sent with each task)


class Engine:
    """A Dask client on a local cluster or a running one (a context manager).

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://10.0.0.5:8786``, ``10.0.0.5:8786``); None:
        an in-process LocalCluster.
    workers : int
        Worker processes of the LocalCluster; 0: one per core. Ignored with ``scheduler``.
    timeout : float
        Seconds to wait for the scheduler (:data:`CONNECT_TIMEOUT`).

    Raises
    ------
    FtcClusterError
        If the scheduler does not answer within ``timeout``.
    FtcParameterError
        For a negative ``workers`` or a malformed address.
    """

    def __init__(self, scheduler: str | None = None, workers: int = 0, *,
                 timeout: float = CONNECT_TIMEOUT) -> None:
        if workers < 0:
            raise FtcParameterError("--workers", f"expected 0 (one per core) or more, got "
                                                 f"{workers}")
        from distributed import Client, LocalCluster

        self.cluster: Any = None
        self.scheduler = scheduler
        if scheduler:
            address = scheduler if "://" in scheduler else f"tcp://{scheduler}"
            host, _, port = address.split("://", 1)[1].rpartition(":")
            if not host or not port.isdigit():
                raise FtcParameterError("--scheduler", f"expected HOST:PORT or "
                                                       f"tcp://HOST:PORT, got {scheduler!r}")
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
            t0 = time.monotonic()
            try:
                self.client = Client(address, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise FtcClusterError(
                    f"--scheduler {scheduler}: no Dask scheduler answered within "
                    f"{time.monotonic() - t0:.1f} s ({type(exc).__name__}: {exc}); start one "
                    f"with 'dask scheduler' and workers with 'dask worker {address}'") from None
            logging.getLogger("distributed").setLevel(logging.ERROR)
            self.description = f"Dask scheduler {address}"
        else:
            n = workers or os.cpu_count() or 1
            # the workers ignore SIGINT (a terminal's Ctrl-C reaches the whole process group):
            # this client stops, keeps its rows and closes the cluster, without a traceback
            # from every worker; a disposition of SIG_IGN survives the spawn's exec
            # workers forked from this process, with the closed loop's kernels loaded first,
            # start in about 1 s and answer at once; spawned ones (Dask's default) import
            # the package and load numba's cache again: 5-6 s to start, 2-6 s to the first
            # result here (2 workers, a loaded machine)
            import dask
            import multiprocessing

            method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
            if method == "fork":
                warm()
            main = threading.current_thread() is threading.main_thread()
            old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
            try:
                with dask.config.set({"distributed.worker.multiprocessing-method": method}):
                    self.cluster = LocalCluster(n_workers=n, threads_per_worker=1,
                                                processes=True, dashboard_address=":0",
                                                silence_logs=logging.ERROR)
            finally:
                if main:
                    signal.signal(signal.SIGINT, old)
            self.client = Client(self.cluster, set_as_default=False)
            self.description = f"local Dask cluster, {n} worker processes"

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the client (and the local cluster)."""
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        try:
            self.client.close(timeout=5)
        except Exception:  # noqa: BLE001 - closing after an interrupt: nothing left to save
            pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=5)
            except Exception:  # noqa: BLE001
                pass

    def threads(self) -> int:
        """Worker threads now in the cluster."""
        return int(sum(self.client.nthreads().values()))

    def map(self, study: Runnable, indices: Iterable[int],
            on_batch: Callable[[list[tuple[int, Any]]], None], *, task_seconds: float = 1.0,
            max_batch: int = 10_000, window: int | None = None) -> MapStats:
        """Run ``study.run(i)`` for every ``i`` of ``indices`` on the cluster.

        ``on_batch([(i, result), ...])`` is called in this thread as each batch comes back;
        every index comes back exactly once (a batch lost with its worker runs again).

        Raises
        ------
        FtcClusterError
            If no worker has been in the cluster for :data:`NO_WORKER_TIMEOUT`, or a batch
            failed :data:`RETRIES` times over.
        """
        import pickle

        from distributed import as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker

        todo = deque(sorted({int(i) for i in indices}))
        stats = MapStats(bytes_in=len(pickle.dumps(study)))
        t0 = time.monotonic()
        inflight: dict[Any, tuple[list[int], int]] = {}
        # results come with the futures (a result() call per future is a round trip to the
        # client's event loop: 76 tasks/s against 200 for map + gather here, under load)
        ready = as_completed(with_results=True, raise_errors=False, loop=self.client.loop)
        per_run: float | None = None
        seen: set[int] = set()
        no_workers_since: float | None = None
        threads = max(self.threads(), 1)
        checked = time.monotonic()

        def submit(batch: list[int], attempt: int) -> None:
            key = f"ftc-{study.key[:10]}-{batch[0]}-{len(batch)}-{uuid.uuid4().hex[:8]}"
            fut = self.client.submit(run_batch, study, batch, key=key, pure=False, retries=0)
            inflight[fut] = (batch, attempt)
            ready.add(fut)
            stats.tasks += 1

        try:
            while todo or inflight:
                cap = window or 2 * threads
                while todo and len(inflight) < cap:
                    if per_run is None:
                        size = 1
                    else:
                        # each task about task_seconds of work, and no more than
                        # MAX_TASK_RATE tasks per second over the whole cluster
                        secs = max(task_seconds, threads / MAX_TASK_RATE)
                        size = int(max(1, min(max_batch, secs / max(per_run, 1e-6))))
                        size = min(size, max(1, math.ceil(len(todo) / (2 * threads))))
                    batch = [todo.popleft() for _ in range(min(size, len(todo)))]
                    stats.largest_batch = max(stats.largest_batch, len(batch))
                    submit(batch, 0)
                done = ready.next_batch(block=False) if ready.has_ready() else []
                now = time.monotonic()
                if now - checked > 2.0:      # who is there: the window, and no worker at all
                    checked = now
                    threads = self.threads()
                    if threads == 0:
                        no_workers_since = no_workers_since or now
                        if now - no_workers_since > NO_WORKER_TIMEOUT:
                            left = len(todo) + sum(len(b) for b, _ in inflight.values())
                            raise FtcClusterError(f"{self.description}: no worker for "
                                                  f"{NO_WORKER_TIMEOUT:g} s; {left} runs not "
                                                  f"done")
                        threads = 1
                    else:
                        no_workers_since = None
                if not done:
                    time.sleep(0.002)
                    continue
                for fut, res in done:
                    batch, attempt = inflight.pop(fut)
                    if fut.status == "finished":
                        rows, secs, cpu = res
                        stats.cpu_s += cpu
                        fresh = [(i, r) for i, r in rows if i not in seen]
                        seen.update(i for i, _ in fresh)
                        stats.runs += len(fresh)
                        stats.compute_s += secs
                        per_run = stats.compute_s / max(stats.runs, 1)
                        if fresh:
                            on_batch(fresh)
                        continue
                    exc = res if isinstance(res, BaseException) else None
                    if exc is None:
                        try:
                            exc = fut.exception()
                        except FutureCancelledError as err:
                            exc = err
                    if not isinstance(exc, (KilledWorker, FutureCancelledError)):
                        raise FtcClusterError(f"runs {batch[0]}..{batch[-1]}: "
                                              f"{type(exc).__name__}: {exc}") from exc
                    if attempt + 1 >= RETRIES:
                        raise FtcClusterError(f"runs {batch[0]}..{batch[-1]} failed "
                                              f"{RETRIES} times; last: {type(exc).__name__}: "
                                              f"{exc}")
                    stats.resubmitted += 1
                    submit(batch, attempt + 1)
        finally:
            for fut in inflight:
                fut.cancel()
            stats.wall_s = time.monotonic() - t0
        return stats
