"""Many batches: in this process, over a pool of at most :data:`MAX_WORKERS` processes, or on a Dask
cluster (``--dask tcp://host:port``); progress on stderr. Results come back in task order."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

from tools.campaign.batch import run_batch
from tools.campaign.spec import MAX_WORKERS, PROG, BatchTask


class Progress:
    """A one-line progress bar on stderr (simulated landing-seconds done of the total)."""

    def __init__(self, total: float, enabled: bool = True, stream: IO[str] | None = None) -> None:
        self.total = max(float(total), 1e-9)
        self.done = 0.0
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self._last = 0.0

    def add(self, amount: float) -> None:
        self.done = min(self.total, self.done + amount)
        now = time.perf_counter()
        if self.enabled and (now - self._last > 0.5 or self.done >= self.total):
            self._last = now
            frac = self.done / self.total
            bar = "#" * int(30 * frac)
            el = now - self.t0
            eta = el * (1 - frac) / frac if frac > 0 else float("nan")
            self.stream.write(f"\r{PROG} [{bar:<30}] {100 * frac:5.1f} %  {el:6.1f} s  eta {eta:6.1f} s")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _worker(task: BatchTask, queue: Any = None) -> dict[str, Any]:
    """A pool worker's batch; its progress reports go back through ``queue`` (a manager's queue)."""
    cb: Callable[[float], None] | None = None
    if queue is not None:
        def cb(x: float) -> None:
            queue.put(x)
    return run_batch(task, cb)


def _run_dask(tasks: Sequence[BatchTask], results: list[dict[str, Any] | None], bar: Progress,
              dask_address: str | None, dask_client: Any) -> None:
    from distributed import Client, as_completed

    client = dask_client or Client(dask_address, timeout="20s")
    try:
        futs = {client.submit(run_batch, t, pure=False): i for i, t in enumerate(tasks)}
        for fut in as_completed(list(futs)):
            i = futs[fut]
            results[i] = fut.result()
            bar.add(tasks[i].batch * tasks[i].horizon_s)
    finally:
        if dask_client is None:
            client.close()


def _run_here(tasks: Sequence[BatchTask], results: list[dict[str, Any] | None], bar: Progress) -> None:
    for i, t in enumerate(tasks):
        before = bar.done
        results[i] = run_batch(t, bar.add)
        bar.add(before + t.batch * t.horizon_s - bar.done)


def _run_pool(tasks: Sequence[BatchTask], results: list[dict[str, Any] | None], bar: Progress,
              workers: int) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn" if sys.platform == "darwin" else "fork")
    with mp.Manager() as mgr:
        q = mgr.Queue()
        with ProcessPoolExecutor(max_workers=min(int(workers), MAX_WORKERS), mp_context=ctx) as ex:
            pending = {ex.submit(_worker, t, q): i for i, t in enumerate(tasks)}
            while pending:
                done, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
                while not q.empty():
                    bar.add(q.get_nowait())
                for fut in done:
                    i = pending.pop(fut)
                    results[i] = fut.result()


def run_tasks(tasks: Sequence[BatchTask], workers: int = MAX_WORKERS, dask_address: str | None = None,
              progress: bool = True, dask_client: Any = None) -> list[dict[str, Any]]:
    """Run the batches: in this process (``workers <= 1``), a pool of at most 2 processes, or Dask.

    Results come back in task order."""
    total = sum(t.batch * t.horizon_s for t in tasks)
    bar = Progress(total, progress)
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    try:
        if dask_client is not None or dask_address:
            _run_dask(tasks, results, bar, dask_address, dask_client)
        elif workers <= 1 or len(tasks) == 1:
            _run_here(tasks, results, bar)
        else:
            _run_pool(tasks, results, bar, workers)
    finally:
        bar.add(total)  # whatever the per-tick reports missed
        bar.close()
    return [r for r in results if r is not None]
