"""One unit of work for an executor: a Task (picklable, names only) and running it in a worker.

Executors ("sequential", "local", "ray") run Tasks by *name*: the planner and its model are built
inside the worker, so nothing heavy crosses a process boundary.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from sncosim.runner.spec import Cell
from sncosim.runner.store import error_row, model_dir
from sncosim.scenario import Scene


@dataclass(frozen=True)
class Task:
    """What a worker needs to run one cell (picklable; no planner or model objects)."""

    cell_id: str
    scene: Scene
    planner: str
    model: str  # the checkpoint as written ('' = the planner's default); the row's "model"
    model_path: str  # the checkpoint file handed to the planner ('' = the default)
    out_dir: str  # the results folder (absolute, in the worker's file system)
    run_scene: int = -1
    subdir: str = ""  # folder below out_dir for this cell's traces and plans ('' = out_dir itself)


def task_for(cell: Cell, out_dir: Path) -> Task:
    """The Task of a matrix cell: a non-default model runs in ``models/<tag>/`` below the results
    folder so that traces of the same scene and planner with different checkpoints do not
    overwrite each other."""
    return Task(cell.cell_id, cell.scene, cell.planner, cell.model, cell.model_path, str(Path(out_dir).resolve()),
                cell.run_scene, str(model_dir(cell.model)) if cell.model else "")


class CellTimeout(Exception):
    """Raised inside a cell by the alarm of run_task_timed."""


def peak_rss_mb() -> float:
    """This process's peak resident memory (MiB; NaN where unknown)."""
    try:
        import resource

        r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0
    except Exception:  # noqa: BLE001 - not available on this platform
        return math.nan


def run_task(task: Task) -> dict:
    """Run one cell in this process and return its results row (never raises for a scene).

    The row's trace/plans paths are relative to the results folder, with or without a subdir;
    a subdir links ``reference`` to the folder's own, so every checkpoint shares the expert
    reference of a scene.
    """
    from sncosim.runner.cell import run_cell

    root = Path(task.out_dir)
    sub = Path(task.subdir)
    cell_dir = root / sub
    if task.subdir:
        cell_dir.mkdir(parents=True, exist_ok=True)
        link = cell_dir / "reference"
        if not link.exists():
            (root / "reference").mkdir(parents=True, exist_ok=True)
            try:
                os.symlink(os.path.relpath(root / "reference", cell_dir), link, target_is_directory=True)
            except OSError:
                pass  # another worker made it, or no symlinks here: the reference is recomputed
    t0 = time.perf_counter()
    row = run_cell(task.scene, task.planner, cell_dir, task.model_path or None)
    row["model"] = task.model
    for col in ("trace", "plans"):
        if task.subdir and isinstance(row.get(col), str) and row[col]:
            row[col] = str(sub / row[col])
    row["cell"] = task.cell_id
    row["run_scene"] = task.run_scene
    row["cell_wall_s"] = time.perf_counter() - t0
    row["worker_pid"] = os.getpid()
    row["peak_rss_mb"] = peak_rss_mb()
    return row


def task_error_row(task: Task, message: str) -> dict:
    """The results row of a task that produced none (timeout, crashed worker)."""
    row = error_row(task.scene, task.planner, task.model, message)
    row["cell"] = task.cell_id
    row["run_scene"] = task.run_scene
    return row


def run_task_timed(task: Task, timeout_s: float | None) -> dict:
    """run_task with a SIGALRM timeout counted from now (main thread only; else no timeout).
    The alarm interrupts the closed loop between SUMO steps; the episode closes SUMO on the way out."""
    import sncosim.runner.cell  # noqa: F401 - imports are not the cell's time

    use_alarm = bool(timeout_s) and hasattr(signal, "setitimer") and in_main_thread()
    if use_alarm:
        def _alarm(signum, frame):
            raise CellTimeout(f"cell ran past its timeout of {timeout_s:g} s")

        old = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        row = run_task(task)
    except CellTimeout as e:  # raised outside run_cell's own guard
        row = task_error_row(task, f"timeout: {e}")
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    if row.get("status") == "error" and "CellTimeout" in str(row.get("error", "")):
        row["error"] = "timeout: " + str(row["error"]).split(": ", 1)[-1]
    return row


def in_main_thread() -> bool:
    """Whether this is the main thread (where signal handlers can be installed)."""
    return threading.current_thread() is threading.main_thread()
