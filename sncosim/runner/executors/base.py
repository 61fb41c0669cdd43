"""What every executor is: ``run(tasks, on_result, progress)`` calls ``on_result`` once per task."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from sncosim.config import ConfigError
from sncosim.planners.expert import EXPERT_NAME
from sncosim.runner.progress import Progress
from sncosim.runner.task import Task

OnResult = Callable[[Task, dict], None]  # (task, its results row), called in the caller's process


class ExecutorError(ConfigError):
    """An executor cannot be used (unknown name, ray not installed); one line, exit code 2."""


class Executor(Protocol):
    """Runs Tasks somewhere and hands each row back, in the order the tasks finish."""

    name: str
    workers: int | None

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        """Run every task (a failing or timed-out cell is an error row, not an exception)."""
        ...


def run_order(tasks: list[Task]) -> list[Task]:
    """The order an executor starts ``tasks`` in: the expert cells first (each writes its scene's
    reference, so the scene's other planners read it instead of running the expert again), the
    rest in the order given (the matrix runs planner by planner: one reference run per scene)."""
    return sorted(tasks, key=lambda t: t.planner != EXPERT_NAME)
