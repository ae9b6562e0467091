"""The Dask engine: every run once, in batches, whatever happens to a worker."""
from __future__ import annotations

import os
import signal
import time
from typing import Any, Iterator

import pytest

from ftc_control.cluster import engine as eng
from ftc_testing.studies import Square
from ftc_control.cluster.engine import Engine
from ftc_control.errors import FtcClusterError, FtcParameterError


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    from distributed import LocalCluster
    import logging
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.CRITICAL) as c:
        yield c


def test_every_index_comes_back_once_in_batches(cluster: Any) -> None:
    got: dict[int, int] = {}
    sizes = []

    def on_batch(batch: list) -> None:
        sizes.append(len(batch))
        for i, (sq, _) in batch:
            assert i not in got
            got[i] = sq

    with Engine(cluster.scheduler_address) as e:
        stats = e.map(Square(0.002), range(400), on_batch, task_seconds=0.05)
    assert got == {i: i * i for i in range(400)}
    assert stats.runs == 400 and stats.resubmitted == 0
    # the first wave is one run per task; then about task_seconds of runs per task
    assert sizes[0] == 1 and max(sizes) >= 5 and stats.tasks < 200


def test_a_worker_killed_mid_study_loses_nothing_and_counts_nothing_twice(cluster: Any) -> None:
    """SIGKILL one of the two worker processes at about half-way: the study completes, every
    index exactly once (the nanny starts a new worker; its lost tasks run elsewhere)."""
    with Engine(cluster.scheduler_address) as e:
        pids = e.client.run(os.getpid)
        victim = sorted(pids.values())[0]
        seen: list[int] = []
        workers_seen: set[int] = set()
        killed = []

        def on_batch(batch: list) -> None:
            for i, (sq, pid) in batch:
                assert sq == i * i
                seen.append(i)
                workers_seen.add(pid)
            if not killed and len(seen) >= 60:
                os.kill(victim, signal.SIGKILL)
                killed.append(len(seen))

        e.map(Square(0.01), range(120), on_batch, task_seconds=0.05)
    assert killed and sorted(seen) == list(range(120))
    assert victim in workers_seen and len(workers_seen) >= 2


def test_an_error_in_a_run_is_raised_not_retried(cluster: Any) -> None:
    t0 = time.monotonic()
    with Engine(cluster.scheduler_address) as e:
        with pytest.raises(FtcClusterError, match="run 7 broke"):
            e.map(Square(fail_at=7), range(20), lambda batch: None)
    assert time.monotonic() - t0 < 10.0


def test_an_unreachable_scheduler_is_a_clear_error_within_10_s() -> None:
    t0 = time.monotonic()
    with pytest.raises(FtcClusterError, match="no Dask scheduler answered") as exc:
        Engine("tcp://127.0.0.1:9", timeout=eng.CONNECT_TIMEOUT)
    assert time.monotonic() - t0 < 10.0
    assert "127.0.0.1:9" in str(exc.value)


@pytest.mark.parametrize("address", ["tcp://nohostport", "tcp://host:port"])
def test_a_malformed_address_is_refused(address: str) -> None:
    with pytest.raises(FtcParameterError) as exc:
        Engine(address)
    assert exc.value.name == "--scheduler"


def test_negative_workers_are_refused() -> None:
    with pytest.raises(FtcParameterError) as exc:
        Engine(None, -1)
    assert exc.value.name == "--workers"


def test_the_worker_cache_is_bounded() -> None:
    c = eng._Lru(3)
    for k in range(5):
        c[k] = k
    assert list(c) == [2, 3, 4]
    c[2]
    c[5] = 5
    assert list(c) == [4, 2, 5]
