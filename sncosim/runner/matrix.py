"""Scenario matrices: a TOML spec → cells (scene × planner × model) → executors that run them.

A *matrix file* (strict, like scenario files: an unknown key or a wrong type is a ConfigError
naming the file and the key)::

    name = "signalized"                       # required
    description = "..."
    scenarios = ["../intersection.toml"]      # required; paths relative to the matrix file
    planners = ["ml", "ml+fallback", "idm"]   # required; names from `sncosim planners`
    models = ["", "../../models/ml_50h.pt"]   # optional checkpoints ("" = the default one),
                                              # applied to planners whose base is in model_planners
    model_planners = ["ml"]                   # optional (default ["ml"])
    seeds = [1, 2]                            # optional: override every scenario's seeds
    scenes = [0, 1]                           # optional: only these scene indices
    duration_s = 5.0                          # optional: override every scenario's duration_s
    warmup_s = 30.0                           # optional: override every scenario's warmup_s
    timeout_s = 300.0                         # optional per-cell timeout (CLI --timeout wins)

Cells are identified by a content hash of what determines their result (cell_id), so `--resume`
skips a finished cell only when the same cell is asked for again. Executors ("local" process
pool, "sequential", "ray") run cells by *name*: planners and models are built inside the worker.
libsumo runs one simulation per process, so the local pool runs one scene per worker process at
a time; a cell that runs past its timeout has its worker killed and becomes an error row.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from multiprocessing.connection import wait as mp_wait
from pathlib import Path

from sncosim.scenario import ConfigError, ScenarioSpec, Scene, expand_scenes, load_scenario, read_toml

DEFAULT_MODEL_PLANNERS = ("ml",)
MAX_TASKS_PER_CHILD = 25  # cells a local worker runs before it is replaced (bounds memory growth)
KILL_GRACE_S = 2.0  # s between SIGTERM and SIGKILL of a timed-out worker


class ExecutorError(ConfigError):
    """An executor cannot be used (e.g. ray not installed); one line, exit code 2."""


# ------------------------------------------------------------------ spec

_SCHEMA: dict[str, tuple[tuple[type, ...], bool]] = {
    "name": ((str,), True),
    "description": ((str,), False),
    "scenarios": ((list,), True),
    "planners": ((list,), True),
    "models": ((list,), False),
    "model_planners": ((list,), False),
    "seeds": ((list,), False),
    "scenes": ((list,), False),
    "duration_s": ((int, float), False),
    "warmup_s": ((int, float), False),
    "timeout_s": ((int, float), False),
}


@dataclass(frozen=True)
class MatrixSpec:
    """One matrix file, validated; scenario paths resolved against the file's folder."""

    path: Path | None
    name: str
    description: str
    scenarios: tuple[Path, ...]
    planners: tuple[str, ...]
    models: tuple[str, ...] = ("",)
    model_planners: tuple[str, ...] = DEFAULT_MODEL_PLANNERS
    seeds: tuple[int, ...] | None = None
    scenes: tuple[int, ...] | None = None
    duration_s: float | None = None
    warmup_s: float | None = None
    timeout_s: float | None = None
    raw: dict = field(default_factory=dict, compare=False)  # as written (for the manifest)


def _fail(path, key: str, problem: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {problem}")


def _typename(types: tuple[type, ...]) -> str:
    return " or ".join("number" if t in (int, float) else t.__name__ for t in types)


def _list_of(path, key: str, values: list, typ: type) -> tuple:
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, typ):
            raise _fail(path, f"{key}[{i}]", f"expected {typ.__name__}, got {type(v).__name__}")
    return tuple(values)


def parse_matrix(raw: dict, path: Path | str, base: Path, check_planners: bool = True) -> MatrixSpec:
    """Validate a matrix dict (``path`` names it in errors; relative paths resolve against ``base``)."""
    for key in raw:
        if key not in _SCHEMA:
            raise _fail(path, key, f"unknown key (allowed: {', '.join(sorted(_SCHEMA))})")
    for key, (types, required) in _SCHEMA.items():
        if key not in raw:
            if required:
                raise _fail(path, key, "missing required key")
            continue
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, types):
            raise _fail(path, key, f"expected {_typename(types)}, got {type(v).__name__}")
    scenarios = []
    for i, s in enumerate(_list_of(path, "scenarios", raw["scenarios"], str)):
        p = (base / s).resolve()
        if not p.is_file():
            raise _fail(path, f"scenarios[{i}]", f"file not found: {s}")
        scenarios.append(p)
    if not scenarios:
        raise _fail(path, "scenarios", "must not be empty")
    planners = _list_of(path, "planners", raw["planners"], str)
    if not planners:
        raise _fail(path, "planners", "must not be empty")
    if len(set(planners)) != len(planners):
        raise _fail(path, "planners", "lists a planner twice")
    if check_planners:
        from sncosim.planners.registry import planner_names

        known = planner_names()
        for i, p in enumerate(planners):
            if p not in known:
                raise _fail(path, f"planners[{i}]", f"unknown planner '{p}' (known: {', '.join(known)})")
    models = _list_of(path, "models", raw.get("models", [""]), str) or ("",)
    if len(set(models)) != len(models):
        raise _fail(path, "models", "lists a checkpoint twice")
    for i, m in enumerate(models):
        if m and not (base / m).is_file():
            raise _fail(path, f"models[{i}]", f"checkpoint not found: {m}")
    model_planners = _list_of(path, "model_planners", raw.get("model_planners", list(DEFAULT_MODEL_PLANNERS)), str)
    seeds = _list_of(path, "seeds", raw["seeds"], int) if "seeds" in raw else None
    if seeds is not None and not seeds:
        raise _fail(path, "seeds", "must not be empty")
    scenes = _list_of(path, "scenes", raw["scenes"], int) if "scenes" in raw else None
    for key in ("duration_s", "warmup_s", "timeout_s"):
        if key in raw and (raw[key] < 0 or (key != "warmup_s" and raw[key] == 0)):
            raise _fail(path, key, "must be positive")
    return MatrixSpec(
        path=Path(path) if path else None,
        name=raw["name"],
        description=raw.get("description", ""),
        scenarios=tuple(scenarios),
        planners=planners,
        models=models,
        model_planners=model_planners,
        seeds=seeds,
        scenes=scenes,
        duration_s=float(raw["duration_s"]) if "duration_s" in raw else None,
        warmup_s=float(raw["warmup_s"]) if "warmup_s" in raw else None,
        timeout_s=float(raw["timeout_s"]) if "timeout_s" in raw else None,
        raw=dict(raw),
    )


def load_matrix(path: str | Path, check_planners: bool = True) -> MatrixSpec:
    """Read and validate a matrix TOML file (raises ConfigError with a one-line message)."""
    path = Path(path)
    return parse_matrix(read_toml(path), path, path.parent, check_planners=check_planners)


# ------------------------------------------------------------------ cells


@dataclass(frozen=True)
class Cell:
    """One (scene, planner, model) run. ``model`` is the checkpoint as written in the matrix
    ('' = default); ``model_path`` the resolved file handed to the planner."""

    scene: Scene
    planner: str
    model: str = ""
    model_path: str = ""
    scenario_file: str = ""  # the scenario file, relative to the working directory when possible
    run_scene: int = -1  # index of the same scene in the scenario file as written (-1: none, the matrix
    #                      changes its duration or warm-up, or uses a seed the file does not list)

    @property
    def key(self) -> tuple:
        """Sort key of results.parquet."""
        return (self.scene.scenario, self.scene.index, self.planner, self.model, self.scene.seed)

    @property
    def cell_id(self) -> str:
        """Content hash of everything that determines the cell's result (16 hex digits)."""
        s = self.scene
        ident = {
            "scenario": s.scenario, "index": s.index, "seed": s.seed, "planner": self.planner, "model": self.model,
            "route": list(s.ego_route), "begin": s.begin_s, "warmup": s.warmup_s, "duration": s.duration_s,
            "step": s.step_s, "network": s.network.name, "routes": [p.name for p in s.route_files],
            "additional": [p.name for p in s.additional_files],
        }
        return hashlib.sha1(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]


def _relpath(p: Path) -> str:
    try:
        return os.path.relpath(p)
    except ValueError:  # another drive on Windows
        return str(p)


def planner_takes_model(planner: str, model_planners: Iterable[str]) -> bool:
    from sncosim.planners.registry import FALLBACK_SUFFIX

    base = planner[: -len(FALLBACK_SUFFIX)] if planner.endswith(FALLBACK_SUFFIX) else planner
    return base in tuple(model_planners)


def scenario_specs(spec: MatrixSpec) -> list[ScenarioSpec]:
    """The matrix's scenario files with its overrides applied (names must be unique)."""
    out = []
    names: dict[str, Path] = {}
    for p in spec.scenarios:
        sc = load_scenario(p)
        if sc.name in names:
            raise _fail(spec.path, "scenarios", f"two scenario files named '{sc.name}': {names[sc.name]} and {p}")
        names[sc.name] = p
        changes = {}
        if spec.seeds is not None:
            changes["seeds"] = spec.seeds
        if spec.duration_s is not None:
            changes["duration_s"] = spec.duration_s
        if spec.warmup_s is not None:
            changes["warmup_s"] = spec.warmup_s
        out.append(replace(sc, **changes) if changes else sc)
    return out


def expand_cells(spec: MatrixSpec) -> list[Cell]:
    """Every cell of the matrix, sorted by Cell.key."""
    cells = []
    base = spec.path.parent if spec.path else Path(".")
    for sc in scenario_specs(spec):
        scenes = expand_scenes(sc)
        original = load_scenario(sc.path).seeds
        same_timing = spec.duration_s is None and spec.warmup_s is None
        if spec.scenes is not None:
            scenes = [s for s in scenes if s.index in spec.scenes]
        for scene in scenes:
            for planner in spec.planners:
                models = spec.models if planner_takes_model(planner, spec.model_planners) else ("",)
                for m in models:
                    mpath = str((base / m).resolve()) if m else ""
                    ego, seed = divmod(scene.index, len(sc.seeds))[0], scene.seed
                    run_scene = ego * len(original) + original.index(seed) if same_timing and seed in original else -1
                    cells.append(Cell(scene, planner, m, mpath, _relpath(sc.path), run_scene))
    cells.sort(key=lambda c: c.key)
    return cells


def overrides_scenarios(spec: MatrixSpec) -> bool:
    """Whether the matrix changes scenes (then `sncosim run <scenario>` would not reproduce them)."""
    return spec.seeds is not None or spec.duration_s is not None or spec.warmup_s is not None


# ------------------------------------------------------------------ one task (runs in a worker)


@dataclass(frozen=True)
class Task:
    """What a worker needs to run one cell (picklable; no planner or model objects)."""

    cell_id: str
    scene: Scene
    planner: str
    model: str
    model_path: str
    out_dir: str  # the results folder (absolute, in the worker's file system)
    run_scene: int = -1


def task_for(cell: Cell, out_dir: Path) -> Task:
    return Task(cell.cell_id, cell.scene, cell.planner, cell.model, cell.model_path, str(Path(out_dir).resolve()),
                cell.run_scene)


def _model_tag(model: str) -> str:
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(model).stem)[:40]
    return f"{stem}-{hashlib.sha1(model.encode()).hexdigest()[:8]}"


def _peak_rss_mb() -> float:
    try:
        import resource

        r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0
    except Exception:  # noqa: BLE001 - not available on this platform
        return math.nan


def run_task(task: Task) -> dict:
    """Run one cell in this process and return its results row (never raises for a scene).

    A non-default model runs in ``models/<tag>/`` below the results folder so that traces of the
    same scene and planner with different checkpoints do not overwrite each other; the row's
    trace/plans paths are relative to the results folder either way.
    """
    from sncosim.runner.cell import run_cell

    root = Path(task.out_dir)
    sub = Path("models") / _model_tag(task.model) if task.model else Path()
    cell_dir = root / sub
    if task.model:
        cell_dir.mkdir(parents=True, exist_ok=True)
        link = cell_dir / "reference"  # share the expert reference across checkpoints
        if not link.exists():
            (root / "reference").mkdir(parents=True, exist_ok=True)
            try:
                os.symlink(os.path.join("..", "..", "reference"), link, target_is_directory=True)
            except OSError:
                pass  # another worker made it, or no symlinks here: the reference is recomputed
    t0 = time.perf_counter()
    row = run_cell(task.scene, task.planner, cell_dir, task.model_path or None)
    row["model"] = task.model
    for col in ("trace", "plans"):
        if task.model and isinstance(row.get(col), str) and row[col]:
            row[col] = str(sub / row[col])
    row["cell"] = task.cell_id
    row["run_scene"] = task.run_scene
    row["cell_wall_s"] = time.perf_counter() - t0
    row["worker_pid"] = os.getpid()
    row["peak_rss_mb"] = _peak_rss_mb()
    return row


def error_row(task: Task, message: str) -> dict:
    """A results row for a cell that produced none (timeout, crashed worker)."""
    from sncosim.runner.cell import RESULT_COLUMNS

    s = task.scene
    row = {
        "scenario": s.scenario, "scene": s.index, "scene_id": s.scene_id, "planner": task.planner,
        "model": task.model, "seed": s.seed, "status": "error", "error": message[:500],
    }
    for col in RESULT_COLUMNS:
        row.setdefault(col, math.nan if col not in ("trace", "plans", "end_reason") else "")
    row["cell"] = task.cell_id
    row["run_scene"] = task.run_scene
    return row


class CellTimeout(Exception):
    """Raised inside a cell by the sequential executor's alarm."""


# ------------------------------------------------------------------ progress


class Progress:
    """A live one-line status on stderr: cells done / failed / running, rate and ETA."""

    def __init__(self, total: int, skipped: int = 0, stream=None, min_interval_s: float | None = None):
        self.total = total
        self.skipped = skipped
        self.done = 0
        self.failed = 0
        self.running = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s if min_interval_s is not None else (0.2 if self.tty else 10.0)
        self.t0 = time.perf_counter()
        self._last = 0.0

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        todo = self.total - self.skipped
        finished = self.done + self.failed
        rate = finished / el if el > 0 else 0.0
        eta = (todo - finished) / rate if rate > 0 else math.nan
        width = 24
        filled = int(width * (finished + self.skipped) / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        eta_s = "--:--" if math.isnan(eta) else f"{int(eta) // 60:d}:{int(eta) % 60:02d}"
        skip = f" skipped {self.skipped}" if self.skipped else ""
        return (f"[{bar}] {finished + self.skipped}/{self.total} cells: ok {self.done} failed {self.failed} "
                f"running {self.running}{skip} | {rate * 60:.1f}/min | elapsed {int(el) // 60:d}:{int(el) % 60:02d} "
                f"ETA {eta_s}")

    def update(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        if self.tty:
            self.stream.write("\r\x1b[2K" + self.line())
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def finish(self) -> None:
        self.update(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ------------------------------------------------------------------ executors

OnResult = Callable[[Task, dict], None]


class SequentialExecutor:
    """Every cell in this process, one after the other (debugging, tiny matrices). The timeout is
    a SIGALRM raised between SUMO steps (main thread only)."""

    name = "sequential"

    def __init__(self, workers: int = 1, timeout_s: float | None = None, **_):
        self.timeout_s = timeout_s

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        for task in tasks:
            if progress:
                progress.running = 1
                progress.update()
            row = run_task_timed(task, self.timeout_s)
            if progress:
                progress.running = 0
            on_result(task, row)


def run_task_timed(task: Task, timeout_s: float | None) -> dict:
    """run_task with a SIGALRM timeout counted from now (main thread only; else no timeout).
    The alarm interrupts the closed loop between SUMO steps; the episode closes SUMO on the way out."""
    import sncosim.runner.cell  # noqa: F401 - imports are not the cell's time

    use_alarm = bool(timeout_s) and hasattr(signal, "setitimer") and _main_thread()
    if use_alarm:
        def _alarm(signum, frame):
            raise CellTimeout(f"cell ran past its timeout of {timeout_s:g} s")

        old = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        row = run_task(task)
    except CellTimeout as e:  # raised outside run_cell's own guard
        row = error_row(task, f"timeout: {e}")
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    if row.get("status") == "error" and "CellTimeout" in str(row.get("error", "")):
        row["error"] = "timeout: " + str(row["error"]).split(": ", 1)[-1]
    return row


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _worker_main(conn) -> None:
    """A local worker: import the runner, say "ready", then receive a Task and send back its row
    until told to stop (None) or orphaned (the parent went away)."""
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
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="sncosim-cell")
        self.proc.start()
        child.close()
        self.ready = False
        self.task: Task | None = None
        self.started = 0.0
        self.count = 0

    def submit(self, task: Task) -> None:
        self.task = task
        self.started = time.monotonic()
        self.conn.send(task)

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


MAX_START_FAILURES = 3  # consecutive workers that die before "ready": give up (broken install)


class LocalExecutor:
    """A pool of ``workers`` spawned processes, one running scene each (libsumo: one simulation
    per process). Planners and models are built in the worker. A worker is replaced after
    ``max_tasks_per_child`` cells, after an error row (libsumo state may be dirty) and when it
    dies; a cell past ``timeout_s`` (counted from when a ready worker received it) has its worker
    killed and becomes an error row, and the pool goes on."""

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
        pending = deque(tasks)
        pool: list[_Worker | None] = []
        start_failures = 0
        try:
            pool = [_Worker(ctx) for _ in range(min(self.workers, len(tasks)))]
            while True:
                for w in pool:
                    if w.ready and w.task is None and pending:
                        w.submit(pending.popleft())
                busy = [w for w in pool if w.task is not None]
                if progress:
                    progress.running = len(busy)
                    progress.update()
                if not busy and not pending:
                    break
                waiting = [w for w in pool if w.task is not None or not w.ready]
                mp_wait([w.conn for w in waiting] + [w.proc.sentinel for w in waiting], timeout=0.2)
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
                            row, dead = error_row(task, f"worker died (exit code {w.proc.exitcode})"), True
                    elif not w.proc.is_alive():
                        row, dead = error_row(task, f"worker died (exit code {w.proc.exitcode})"), True
                    elif self.timeout_s and now - w.started > self.timeout_s:
                        row = error_row(task, f"timeout: cell ran past its timeout of {self.timeout_s:g} s")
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


RAY_BACKSTOP_FACTOR, RAY_BACKSTOP_S = 2.0, 60.0  # a Ray task is cancelled past 2 x timeout + 60 s (worker start,
#                                                 a hang in C code the alarm cannot interrupt)


class RayExecutor:
    """Cells as Ray tasks (``pip install 'sncosim[ray]'``; ``address`` of a running cluster or
    None for a local one). One scene per Ray worker process at a time. The timeout is an alarm in
    the worker from the cell's start; a task that outlives it by far is cancelled (force=True)."""

    name = "ray"

    def __init__(self, workers: int | None = None, timeout_s: float | None = None, address: str | None = None,
                 max_tasks_per_child: int = MAX_TASKS_PER_CHILD, **_):
        self.workers = workers
        self.timeout_s = timeout_s
        self.address = address
        self.max_tasks_per_child = max_tasks_per_child

    def run(self, tasks: list[Task], on_result: OnResult, progress: Progress | None = None) -> None:
        ray = import_ray()
        if not ray.is_initialized():
            kw = {"address": self.address} if self.address else {"num_cpus": self.workers or os.cpu_count()}
            ray.init(ignore_reinit_error=True, log_to_driver=False, include_dashboard=False, **kw)
        remote = ray.remote(num_cpus=1, max_calls=self.max_tasks_per_child, max_retries=0)(run_task_timed)
        slots = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        pending = deque(tasks)
        running: dict = {}  # ref -> (task, start)
        while pending or running:
            while pending and len(running) < slots:
                t = pending.popleft()
                running[remote.remote(t, self.timeout_s)] = (t, time.monotonic())
            if progress:
                progress.running = len(running)
                progress.update()
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
            for ref in ready:
                task, _start = running.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - a crashed or cancelled Ray worker
                    row = error_row(task, f"ray task failed: {type(e).__name__}: {str(e).splitlines()[0][:300]}")
                on_result(task, row)
            if self.timeout_s:  # the worker's own alarm counts from the cell's start; this is the backstop
                now = time.monotonic()
                for ref, (task, start) in list(running.items()):
                    if now - start > RAY_BACKSTOP_FACTOR * self.timeout_s + RAY_BACKSTOP_S:
                        ray.cancel(ref, force=True)
                        running.pop(ref)
                        on_result(task, error_row(task, f"timeout: cell ran past its timeout of {self.timeout_s:g} s"))


def import_ray():
    try:
        import ray
    except ImportError:
        raise ExecutorError("--executor ray: ray is not installed (pip install 'sncosim[ray]')") from None
    return ray


EXECUTORS = {"local": LocalExecutor, "sequential": SequentialExecutor, "ray": RayExecutor}


def make_executor(name: str, **kwargs):
    if name not in EXECUTORS:
        raise ExecutorError(f"--executor {name}: unknown executor (known: {', '.join(EXECUTORS)})")
    return EXECUTORS[name](**kwargs)


# ------------------------------------------------------------------ a whole matrix run


@dataclass
class MatrixRun:
    """What run_matrix did."""

    out: Path
    results: object  # pandas DataFrame (results.parquet)
    cells: int
    skipped: int
    failed: int
    report: Path | None = None


def model_info(spec: MatrixSpec) -> dict:
    """Per checkpoint (as written): metadata from the checkpoint and a model card beside it
    (``<checkpoint>.card.json`` or ``<checkpoint stem>.json``), where readable; {} otherwise."""
    base = spec.path.parent if spec.path else Path(".")
    out = {}
    for m in spec.models:
        if not m:
            continue
        info: dict = {}
        p = (base / m).resolve()
        try:
            from sncosim.ml.checkpoint import read_checkpoint

            meta = read_checkpoint(p).get("meta") or {}
            info["meta"] = {k: v for k, v in meta.items() if isinstance(v, (int, float, str, bool))}
        except Exception:  # noqa: BLE001 - no metadata is fine: the report skips what it lacks
            pass
        for card in (p.with_name(p.name + ".card.json"), p.with_suffix(".json")):
            if card.is_file():
                try:
                    info["card"] = json.loads(card.read_text())
                    break
                except ValueError:
                    pass
        out[m] = info
    return out


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def run_matrix(spec: MatrixSpec, out: str | Path, executor: str = "local", workers: int | None = None,
               resume: bool = False, timeout_s: float | None = None, only: Iterable[str] | None = None,
               ray_address: str | None = None, progress: bool = True, report: bool = True,
               max_tasks_per_child: int = MAX_TASKS_PER_CHILD) -> MatrixRun:
    """Run every cell of ``spec`` (or the cells whose id starts with one of ``only``) into ``out``.

    Finished cells are written one file each as they come in; with ``resume`` the cells already in
    ``out`` are skipped. results.parquet, the manifest and (``report``) the HTML report are written
    at the end — also after Ctrl-C, from the cells that finished.
    """
    from sncosim.runner.store import ResultStore, environment, now_iso

    out = Path(out)
    cells = expand_cells(spec)
    if only:
        prefixes = tuple(only)
        cells = [c for c in cells if c.cell_id.startswith(prefixes)]
        if not cells:
            raise ConfigError(f"--cell {', '.join(prefixes)}: no such cell in {spec.path}")
    store = ResultStore(out)
    done = store.finished()
    mine = [c for c in cells if c.cell_id in done]
    if mine and not resume:
        raise ConfigError(f"{out}: already holds {len(mine)} cells of this matrix; pass --resume to keep them "
                          "or choose another --out")
    timeout_s = timeout_s if timeout_s is not None else spec.timeout_s
    ex = make_executor(executor, workers=workers, timeout_s=timeout_s, address=ray_address,
                       max_tasks_per_child=max_tasks_per_child)
    if executor == "ray":
        import_ray()  # fail before any work
    out.mkdir(parents=True, exist_ok=True)
    nets = {}
    for c in cells:
        nets.setdefault(c.scene.scenario, c.scene.network)
    for name, net in nets.items():
        store.write_map(name, net)
    previous = store.read_manifest() if resume else {}
    manifest = {
        "format": "sncosim-results",
        "version": 1,
        "matrix": {
            "name": spec.name,
            "file": _relpath(spec.path) if spec.path else "",
            "as_written": spec.raw,
            "scenario_files": {sc.name: _relpath(sc.path) for sc in scenario_specs(spec)},
            "overrides_scenarios": overrides_scenarios(spec),
        },
        "models": model_info(spec),
        "cells": len(cells),
        "cell_ids": [c.cell_id for c in cells],
        "executor": {"name": executor, "workers": getattr(ex, "workers", 1), "timeout_s": timeout_s,
                     "ray_address": ray_address or ""},
        "environment": environment(),
        "started": previous.get("started") or now_iso(),
        "resumed": [*previous.get("resumed", []), now_iso()] if resume and previous else [],
        "finished": None,
        "status": "running",
    }
    store.write_manifest(manifest)
    # planner by planner, so that the scene's expert reference (cached in DIR/reference) is computed
    # once, by the first planner's cell, rather than by several workers at the same time
    rank = {p: i for i, p in enumerate(spec.planners)}
    todo = sorted((c for c in cells if c.cell_id not in done), key=lambda c: (rank.get(c.planner, 0), c.model, c.key))
    prog = Progress(len(cells), skipped=len(cells) - len(todo)) if progress else None
    failed = 0

    def on_result(task: Task, row: dict) -> None:
        nonlocal failed
        store.write_cell(task.cell_id, row)
        if prog:
            if row.get("status") == "ok":
                prog.done += 1
            else:
                prog.failed += 1
            prog.update()
        if row.get("status") != "ok":
            failed += 1

    status = "interrupted"
    old_term = None
    if _main_thread():  # `kill` stops a matrix like Ctrl-C: finished cells kept, results written
        old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        ex.run([task_for(c, out) for c in todo], on_result, prog)
        status = "complete"
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if prog:
            prog.finish()
        df = store.assemble([c.cell_id for c in cells])
        manifest.update(finished=now_iso(), status=status, cells_finished=len(df),
                        cells_failed=int((df["status"] != "ok").sum()) if len(df) else 0)
        store.write_manifest(manifest)
    report_path = None
    if report:
        from sncosim.report.html import write_report

        report_path = write_report(out)
    return MatrixRun(out, df, len(cells), len(cells) - len(todo), failed, report_path)
