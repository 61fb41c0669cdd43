"""A pool of spawned worker processes on this machine, one running scene each.

libsumo runs one simulation per process, so every worker runs one cell at a time. Planners and
models are built in the worker. A worker is replaced after ``max_tasks_per_child`` cells, after
an error row (libsumo state may be dirty) and when it dies (a worker found dead when it is handed
a cell is replaced and the cell goes to the new one); a cell past ``timeout_s`` (counted
from when a ready worker received it) has its worker killed and becomes an error row, and the
pool goes on.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from collections import deque
from multiprocessing.connection import wait as mp_wait

from sncosim.runner.executors.base import OnResult, run_order
from sncosim.runner.progress import Progress
from sncosim.runner.task import Task, run_task, task_error_row

MAX_TASKS_PER_CHILD = 250  # cells a worker runs before it is replaced (bounds memory growth). A new worker costs
# ~2.5 s CPU (imports, torch, the model); bench/matrix.py measured peak RSS flat over 200 cells in one
# worker (+3.1 % from its 5th cell), so 25 (~8 % of a demo cell's CPU) was mostly restarts
KILL_GRACE_S = 2.0  # s between SIGTERM and SIGKILL of a timed-out worker
MAX_START_FAILURES = 3  # consecutive workers that die before "ready": give up (broken install)
POLL_S = 0.2  # s between looks at the workers


def _worker_main(conn) -> None:
    """A worker: import the runner, say "ready", then receive a Task and send back its row until
    told to stop (None) or orphaned (the parent went away)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    import sncosim.runner.cell  # noqa: F401 - paid before the first cell's clock starts

    try:
        conn.send("ready")
    except OSError:
        return
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        row = run_task(task)
        try:
            conn.send(row)
        except OSError:
            return


class _Worker:
    """One worker process and the pipe to it."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="sncosim-cell")
        self.proc.start()
        child.close()
        self.ready = False
        self.task: Task | None = None
        self.started = 0.0
        self.count = 0

    def submit(self, task: Task) -> bool:
        """Hand ``task`` to this ready worker; False if it died since it said ready (the pipe is
        broken), in which case the task never reached it."""
        try:
            self.conn.send(task)
        except OSError:
            return False
        self.task = task
        self.started = time.monotonic()
        return True

    def stop(self, kill: bool = False) -> None:
        if self.proc.is_alive():
            if not kill:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
                self.proc.join(1.0)
            if self.proc.is_alive():
                self.proc.terminate()
                self.proc.join(KILL_GRACE_S)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join(1.0)
        self.conn.close()


class LocalExecutor:
    """``workers`` spawned processes (default os.cpu_count()), one running scene each."""

    name = "local"

    def __init__(self, workers: int | None = None, timeout_s: float | None = None,
                 max_tasks_per_child: int = MAX_TASKS_PER_CHILD, start_method: str = "spawn", **_):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.timeout_s = timeout_s
        self.max_tasks_per_child = max(1, max_tasks_per_child)
        self.start_method = start_method

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        if not tasks:
            return
        ctx = mp.get_context(self.start_method)
        pending = deque(run_order(tasks))
        pool: list[_Worker | None] = []
        start_failures = 0
        try:
            pool = [_Worker(ctx) for _ in range(min(self.workers, len(tasks)))]
            while True:
                for i, w in enumerate(pool):
                    if w.ready and w.task is None and pending:
                        task = pending.popleft()
                        if not w.submit(task):  # died while idle: the task goes to a fresh worker
                            pending.appendleft(task)
                            w.stop(kill=True)
                            pool[i] = _Worker(ctx)
                busy = [w for w in pool if w.task is not None]
                if progress:
                    progress.set_running(len(busy))
                if not busy and not pending:
                    break
                waiting = [w for w in pool if w.task is not None or not w.ready]
                mp_wait([w.conn for w in waiting] + [w.proc.sentinel for w in waiting], timeout=POLL_S)
                now = time.monotonic()
                for i, w in enumerate(list(pool)):
                    if not w.ready:
                        try:
                            w.ready = w.conn.poll() and w.conn.recv() == "ready"
                        except (EOFError, OSError):
                            w.ready = False
                        if w.ready:
                            start_failures = 0
                        elif not w.proc.is_alive():
                            start_failures += 1
                            if start_failures >= MAX_START_FAILURES:
                                raise RuntimeError(f"cell worker processes die at start (exit code {w.proc.exitcode})")
                            w.stop(kill=True)
                            pool[i] = _Worker(ctx)
                        continue
                    if w.task is None:
                        continue
                    task, row, dead = w.task, None, False
                    if w.conn.poll():
                        try:
                            row = w.conn.recv()
                        except (EOFError, OSError):
                            row, dead = task_error_row(task, f"worker died (exit code {w.proc.exitcode})"), True
                    elif not w.proc.is_alive():
                        row, dead = task_error_row(task, f"worker died (exit code {w.proc.exitcode})"), True
                    elif self.timeout_s and now - w.started > self.timeout_s:
                        row = task_error_row(task, f"timeout: cell ran past its timeout of {self.timeout_s:g} s")
                        dead = True
                    if row is None:
                        continue
                    w.task = None
                    w.count += 1
                    if dead or row.get("status") != "ok" or w.count >= self.max_tasks_per_child:
                        w.stop(kill=dead)
                        pool[i] = _Worker(ctx) if pending else None
                    on_result(task, row)
                pool = [w for w in pool if w is not None]
        finally:
            for w in pool:
                if w is not None:
                    w.stop(kill=w.task is not None)
