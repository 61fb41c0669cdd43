"""A whole matrix run: cells (runner.spec) → tasks → an executor (runner.executors) → the store.

Finished cells are written one file each as they come in; with ``resume`` the cells already in
the results folder are skipped. results.parquet, the manifest and the HTML report are written at
the end — also after Ctrl-C or SIGTERM, from the cells that finished.
"""

from __future__ import annotations

import signal
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from sncosim.config import ConfigError, fail
from sncosim.files import relative_to_cwd
from sncosim.runner.executors import make_executor
from sncosim.runner.executors.local import MAX_TASKS_PER_CHILD
from sncosim.runner.progress import Progress
from sncosim.runner.spec import Cell, MatrixSpec, expand_cells, overrides_scenarios, scenario_specs
from sncosim.runner.store import ResultStore, model_cards, prepare_folder
from sncosim.runner.task import Task, in_main_thread, task_for


@dataclass(frozen=True)
class MatrixRun:
    """What run_matrix did."""

    out: Path
    results: pd.DataFrame  # results.parquet
    cells: int
    skipped: int
    failed: int
    report: Path | None = None


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def run_matrix(spec: MatrixSpec, out: str | Path, executor: str = "local", workers: int | None = None,
               resume: bool = False, timeout_s: float | None = None, only: Iterable[str] | None = None,
               ray_address: str | None = None, progress: bool = True, report: bool = True,
               max_tasks_per_child: int = MAX_TASKS_PER_CHILD) -> MatrixRun:
    """Run every cell of ``spec`` (or the cells whose id starts with one of ``only``) into ``out``.

    ``timeout_s`` (s, per cell) overrides the matrix's own; ``progress`` draws the status line on
    stderr; ``report`` writes report.html at the end.
    """
    out = Path(out)
    cells = expand_cells(spec)
    check_cells(spec, cells)
    if only:
        prefixes = tuple(only)
        cells = [c for c in cells if c.cell_id.startswith(prefixes)]
        if not cells:
            raise ConfigError(f"--cell {', '.join(prefixes)}: no such cell in {spec.path}")
    timeout_s = timeout_s if timeout_s is not None else spec.timeout_s
    ex = make_executor(executor, workers=workers, timeout_s=timeout_s, address=ray_address,
                       max_tasks_per_child=max_tasks_per_child)
    store = ResultStore(prepare_folder(out))  # nothing is written before the inputs are valid
    with store.lock():  # a second run on the same folder is refused, the first goes on
        return _run_locked(spec, cells, store, ex, executor, resume, timeout_s, ray_address, progress, report)


def check_cells(spec: MatrixSpec, cells: list[Cell]) -> None:
    """ConfigError naming the matrix file when its cells cannot run: no cell at all, a ``scenes``
    index no scenario has, a ``model_planners`` entry that is no planner, a duration shorter than a step."""
    from sncosim.planners.registry import FALLBACK_SUFFIX, planner_names

    source = spec.path or spec.name
    if spec.scenes is not None:
        have = {c.scene.index for c in cells}
        for i, index in enumerate(spec.scenes):
            if index not in have:
                raise fail(source, f"scenes[{i}]", f"no scenario of the matrix has a scene {index}")
    bases = {p[: -len(FALLBACK_SUFFIX)] if p.endswith(FALLBACK_SUFFIX) else p for p in planner_names()}
    for i, p in enumerate(spec.model_planners):
        if p not in bases:
            raise fail(source, f"model_planners[{i}]", f"unknown planner '{p}' (known: {', '.join(sorted(bases))})")
    if any(spec.models) and not any(c.model for c in cells):
        raise fail(source, "models", "no planner of the matrix takes a checkpoint (see model_planners)")
    for c in cells:
        if c.scene.duration_s < c.scene.step_s:
            raise fail(source, "duration_s", f"must be >= step_s ({c.scene.step_s:g}) of {c.scene.scenario}, "
                                             f"got {c.scene.duration_s:g}")
    if not cells:
        raise fail(source, "(file)", "the matrix has no cell")


def _run_locked(spec: MatrixSpec, cells: list[Cell], store: ResultStore, ex, executor: str, resume: bool,
                timeout_s: float | None, ray_address: str | None, progress: bool, report: bool) -> MatrixRun:
    """run_matrix once the folder is locked."""
    out = store.root
    present = store.present()
    mine = [c for c in cells if c.cell_id in present]
    if mine and not resume:
        raise ConfigError(f"{out}: already holds {len(mine)} cells of this matrix; pass --resume to keep them "
                          "or choose another --out")
    done = store.finished() if resume else set()  # crashed and timed-out cells are not done: they run again
    nets = {}
    for c in cells:
        nets.setdefault(c.scene.scenario, c.scene.network)
    for name, net in nets.items():
        store.write_map(name, net)
    manifest = store.start_manifest(
        matrix={
            "name": spec.name,
            "file": relative_to_cwd(spec.path) if spec.path else "",
            "as_written": spec.raw,
            "scenario_files": {sc.name: relative_to_cwd(sc.path) for sc in scenario_specs(spec)},
            "overrides_scenarios": overrides_scenarios(spec),
        },
        models=model_cards(spec.models, spec.base),
        cell_ids=[c.cell_id for c in cells],
        executor={"name": executor, "workers": getattr(ex, "workers", 1), "timeout_s": timeout_s,
                  "ray_address": ray_address or ""},
        resume=resume,
    )
    todo = _run_order([c for c in cells if c.cell_id not in done], spec.planners)
    prog = Progress(len(cells), skipped=len(cells) - len(todo)) if progress else None
    failed = 0

    def on_result(task: Task, row: dict) -> None:
        nonlocal failed
        store.write_cell(task.cell_id, row)
        ok = row.get("status") == "ok"
        if prog:
            prog.cell_finished(ok)
        failed += not ok

    status = "interrupted"
    old_term = None
    if in_main_thread():  # `kill` stops a matrix like Ctrl-C: finished cells kept, results written
        old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        ex.run([task_for(c, out) for c in todo], on_result, prog)
        status = "complete"
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if prog:
            prog.close()
        df = store.assemble([c.cell_id for c in cells])
        store.finish_manifest(manifest, status, df)
    report_path = None
    if report:
        from sncosim.report.html import write_report

        report_path = write_report(out)
    return MatrixRun(out, df, len(cells), len(cells) - len(todo), failed, report_path)


def _run_order(cells: list[Cell], planners: tuple[str, ...]) -> list[Cell]:
    """Planner by planner, so that the scene's expert reference (cached in DIR/reference) is
    computed once, by the first planner's cell, rather than by several workers at the same time."""
    rank = {p: i for i, p in enumerate(planners)}
    return sorted(cells, key=lambda c: (rank.get(c.planner, 0), c.model, c.key))
