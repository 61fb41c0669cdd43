"""Every cell in this process, one after the other (`sncosim run`, debugging, tiny matrices)."""

from __future__ import annotations

from sncosim.runner.executors.base import OnResult, run_order
from sncosim.runner.progress import Progress
from sncosim.runner.task import Task, run_task_timed


class SequentialExecutor:
    """The timeout is a SIGALRM raised between SUMO steps (main thread only)."""

    name = "sequential"

    def __init__(self, workers: int | None = None, timeout_s: float | None = None, **_):
        self.workers = 1
        self.timeout_s = timeout_s

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        for task in run_order(tasks):
            if progress:
                progress.set_running(1)
            row = run_task_timed(task, self.timeout_s)
            if progress:
                progress.set_running(0)
            on_result(task, row)
