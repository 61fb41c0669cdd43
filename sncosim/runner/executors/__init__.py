"""The executor registry: the one place an executor name (``--executor``) becomes an executor."""

from __future__ import annotations

from sncosim.runner.executors.base import Executor, ExecutorError, OnResult
from sncosim.runner.executors.local import LocalExecutor
from sncosim.runner.executors.ray import RayExecutor
from sncosim.runner.executors.sequential import SequentialExecutor

EXECUTORS: dict[str, type] = {"local": LocalExecutor, "sequential": SequentialExecutor, "ray": RayExecutor}

__all__ = ["EXECUTORS", "Executor", "ExecutorError", "OnResult", "executor_names", "make_executor"]


def executor_names() -> tuple[str, ...]:
    return tuple(EXECUTORS)


def make_executor(name: str, **options) -> Executor:
    """The executor ``name`` built with ``options`` (workers, timeout_s, address, max_tasks_per_child);
    ExecutorError for an unknown name or one that cannot run here."""
    if name not in EXECUTORS:
        raise ExecutorError(f"--executor {name}: unknown executor (known: {', '.join(EXECUTORS)})")
    return EXECUTORS[name](**options)
