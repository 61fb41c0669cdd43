"""Cells as Ray tasks (``pip install 'sncosim[ray]'``): a local Ray or a running cluster."""

from __future__ import annotations

import os
import time
from collections import deque

from sncosim.runner.executors.base import ExecutorError, OnResult, run_order
from sncosim.runner.progress import Progress
from sncosim.runner.task import Task, run_task_timed, task_error_row

MAX_TASKS_PER_WORKER = 250  # cells a worker runs before it is replaced (bounds memory growth). A new worker costs
# ~2.5 s CPU (imports, torch, the model); bench/matrix.py measured peak RSS flat over 200 cells in one
# worker (+3.1 % from its 5th cell), so 25 (~8 % of a demo cell's CPU) was mostly restarts
BACKSTOP_FACTOR, BACKSTOP_S = 2.0, 60.0  # a Ray task is cancelled past 2 x timeout + 60 s (worker start,
#                                         a hang in C code the alarm cannot interrupt)
POLL_S = 0.2  # s between looks at the running tasks
CELL_RETRIES = 2  # a cell whose Ray worker process or node died is run again this many times (Ray's
#                   max_retries: system failures only; a failing scene is an error row, never retried)


class RayExecutor:
    """``address`` of a running cluster ('auto', 'HOST:PORT' of its head, 'ray://HOST:PORT'), or None
    for a local one. One scene per Ray worker process at a time (``num_cpus=1``), at most ``workers``
    (or the cluster's CPUs) in flight. A cell whose worker process or node died is run again
    (``retries`` times). The timeout is an alarm in the worker from the cell's start; a task that
    outlives it by far is cancelled (force=True)."""

    name = "ray"

    def __init__(self, workers: int | None = None, timeout_s: float | None = None, address: str | None = None,
                 max_tasks_per_child: int = MAX_TASKS_PER_WORKER, retries: int = CELL_RETRIES, **_):
        self.workers = workers
        self.retries = max(0, retries)
        self.timeout_s = timeout_s
        self.address = address
        self.max_tasks_per_child = max_tasks_per_child
        import_ray()  # fail before any work

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        ray = import_ray()
        if not ray.is_initialized():
            # no address: a new local Ray of our own ("local"; with None, ray.init would join the last
            # cluster started on this machine, e.g. another user's); RAY_ADDRESS counts as --address
            address = self.address or os.environ.get("RAY_ADDRESS")
            kw = {"address": address} if address else {"address": "local", "num_cpus": self.workers or os.cpu_count()}
            try:
                ray.init(ignore_reinit_error=True, log_to_driver=False, include_dashboard=False, **kw)
            except ConnectionError as e:  # no cluster at --address
                msg = _first_line(e)[:200]
                raise ExecutorError(f"--address {address}: no Ray cluster there ({msg})") from None
        remote = ray.remote(num_cpus=1, max_calls=self.max_tasks_per_child, max_retries=self.retries,
                            retry_exceptions=False)(run_task_timed)
        slots = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        pending = deque(run_order(tasks))
        running: dict = {}  # ref -> (task, start)
        while pending or running:
            while pending and len(running) < slots:
                t = pending.popleft()
                running[remote.remote(t, self.timeout_s)] = (t, time.monotonic())
            if progress:
                progress.set_running(len(running))
            ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
            for ref in ready:
                task, _start = running.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - a crashed or cancelled Ray worker
                    row = task_error_row(task, f"ray task failed: {type(e).__name__}: {_first_line(e)[:300]}")
                on_result(task, row)
            if self.timeout_s:  # the worker's own alarm counts from the cell's start; this is the backstop
                now = time.monotonic()
                for ref, (task, start) in list(running.items()):
                    if now - start > BACKSTOP_FACTOR * self.timeout_s + BACKSTOP_S:
                        ray.cancel(ref, force=True)
                        running.pop(ref)
                        on_result(task, task_error_row(task, f"timeout: cell ran past its timeout of "
                                                             f"{self.timeout_s:g} s"))


def _first_line(e: BaseException) -> str:
    return (str(e).splitlines() or [""])[0]


def import_ray():
    """The ray module (ExecutorError when it is not installed)."""
    try:
        import ray
    except ImportError:
        raise ExecutorError("--executor ray: ray is not installed (pip install 'sncosim[ray]')") from None
    return ray
