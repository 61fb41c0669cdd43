"""The results folder of a run: the result schema, every path in the folder, rows, manifest, maps.

    DIR/manifest.json        what ran: the matrix as written, versions, commit, times, cell count
    DIR/cells/<cell>.parquet one finished cell (one results row), written atomically
    DIR/results.parquet      all cells of the matrix, sorted by cell key (rebuilt from cells/)
    DIR/maps/<scenario>.json road geometry for the report (lanes, crosswalks), so the report
                             never needs the network file again
    DIR/traces, plans, reference, models/<tag>/...   written by the cells (sncosim.runner.cell)
    DIR/report.html, DIR/report/                     the report

Every path stored inside the folder is relative to it, so the folder can be moved, copied to
another machine and re-reported (`sncosim report DIR`). Layout and schemas: docs/results.md.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.config import ConfigError, one_line
from sncosim.files import atomic_write, atomic_write_parquet, atomic_write_text
from sncosim.metrics.registry import BUILTIN_NAMES
from sncosim.scenario import Scene

# ------------------------------------------------------------------ schema

RESULT_COLUMNS = (
    "scenario", "scene", "scene_id", "planner", "model", "seed", "status", "error", "miles", "duration_s",
    *BUILTIN_NAMES, "fallback_fraction", "route_completion", "end_reason", "sumo_collision", "wall_s", "trace", "plans",
    "adversaries", "adversary_acted", "adversary_log",
)
CELL_COLUMNS = ("cell", "run_scene", "cell_wall_s", "worker_pid", "peak_rss_mb")  # added to a row by a matrix run
BOOL_COLUMNS = (*BUILTIN_NAMES, "sumo_collision", "adversary_acted")
TEXT_COLUMNS = ("scenario", "scene_id", "planner", "model", "status", "error", "end_reason", "trace", "plans", "cell",
                "adversaries", "adversary_log")
ADVERSARY_LOG_COLUMNS = ("time", "kind", "actor", "action", "acted")  # the adversary log's table (docs/results.md)
SORT_COLUMNS = ("scenario", "scene", "planner", "model", "seed")  # the order of results.parquet
MAX_ERROR_CHARS = 500  # an error row keeps this much of the message
MANIFEST_FORMAT = "sncosim-results"
MANIFEST_VERSION = 1
# DIR/.sncosim.lock: held while a run writes the folder (flock: the OS releases it when the holder dies)
LOCK_NAME = ".sncosim.lock"
# error rows of a cell that did not finish on its own (the executors' messages): not final, --resume runs it again.
# Any other error row (a bad checkpoint, an impossible route, SUMO refusing the scene) is the cell's result.
RETRY_ERROR_PREFIXES = ("worker died", "timeout:", "ray task failed:")


def is_retryable(status: object, error: object) -> bool:
    """Whether a cell row with ``status`` / ``error`` is a crash or a timeout (run again on resume)."""
    return status != "ok" and str(error).startswith(RETRY_ERROR_PREFIXES)


class FolderBusyError(ConfigError):
    """Another process holds the results folder's lock (one line; exit code 2)."""


def prepare_folder(path: str | Path) -> Path:
    """Create the output folder ``path`` (and its parents); ConfigError naming it when it cannot be
    a writable folder (a file, below a file, no permission, name too long, empty)."""
    if not str(path).strip():
        raise ConfigError("--out: the output folder must not be empty")
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not path.is_dir():
            raise NotADirectoryError(20, "not a folder", str(path))
        if not os.access(path, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied", str(path))
    except FileExistsError:
        raise ConfigError(one_line(f"{path}: cannot be the output folder: a file of that name exists")) from None
    except OSError as e:
        raise ConfigError(one_line(f"{path}: cannot be the output folder: {e.strerror or type(e).__name__}")) from None
    return path


def scene_row(scene: Scene, planner: str, model: str = "") -> dict:
    """The identity part of a results row (status 'ok' until something fails)."""
    return {
        "scenario": scene.scenario, "scene": scene.index, "scene_id": scene.scene_id, "planner": planner,
        "model": model, "seed": scene.seed, "status": "ok", "error": "",
        "adversaries": ";".join(a.label for a in scene.adversaries),
    }


def with_defaults(row: dict) -> dict:
    """``row`` with every RESULT_COLUMNS entry present: '' for texts, NaN otherwise (in place)."""
    for col in RESULT_COLUMNS:
        row.setdefault(col, "" if col in TEXT_COLUMNS else math.nan)
    return row


def error_row(scene: Scene, planner: str, model: str, message: str) -> dict:
    """A results row for a cell that produced none (timeout, crashed worker)."""
    return with_defaults({**scene_row(scene, planner, model), "status": "error", "error": message[:MAX_ERROR_CHARS]})


def results_frame(rows: list[dict]) -> pd.DataFrame:
    """Rows as a DataFrame, RESULT_COLUMNS first, then the other keys in the order they came."""
    df = pd.DataFrame(rows)
    return df[[c for c in RESULT_COLUMNS if c in df] + [c for c in df if c not in RESULT_COLUMNS]]


# ------------------------------------------------------------------ paths inside a results folder


def safe_name(name: str) -> str:
    """``name`` usable as a file name: characters other than letters, digits and -_+. become _."""
    return "".join(c if c.isalnum() or c in "-_+." else "_" for c in name)


def trace_path(scene: Scene, planner: str) -> Path:
    return Path("traces") / safe_name(scene.scenario) / f"{scene.index:03d}__{safe_name(planner)}.parquet"


def plans_path(scene: Scene, planner: str) -> Path:
    return Path("plans") / safe_name(scene.scenario) / f"{scene.index:03d}__{safe_name(planner)}.parquet"


def adversary_log_path(scene: Scene, planner: str) -> Path:
    """The adversary log of a cell, beside its trace."""
    return Path("traces") / safe_name(scene.scenario) / f"{scene.index:03d}__{safe_name(planner)}.adversaries.parquet"


def adversary_log_frame(events) -> pd.DataFrame:
    """The adversary events of an episode (time s, kind, actor, action, acted) as a table."""
    return pd.DataFrame(list(events), columns=list(ADVERSARY_LOG_COLUMNS)).astype(
        {"time": float, "kind": str, "actor": str, "action": str, "acted": bool})


def reference_path(scene: Scene) -> Path:
    return Path("reference") / safe_name(scene.scenario) / f"{scene.index:03d}.parquet"


def model_dir(model: str) -> Path:
    """Where the cells of a non-default checkpoint (as written in the matrix) keep their files:
    ``models/<stem>-<hash of the name>``."""
    stem = safe_name(Path(model).stem).replace("+", "_")[:40]
    return Path("models") / f"{stem}-{hashlib.sha1(model.encode()).hexdigest()[:8]}"


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def normalize(df: pd.DataFrame) -> pd.DataFrame:
    """Stable dtypes and column order, whatever mix of ok and error rows went in: events as
    nullable booleans, cause counts as ints (0 when absent), texts as str ('' when absent);
    RESULT_COLUMNS first, then the rest sorted by name."""
    df = df.copy()
    for col in RESULT_COLUMNS:
        if col not in df:
            df[col] = np.nan
    for col in df.columns:
        if col in BOOL_COLUMNS:
            df[col] = df[col].map(lambda v: pd.NA if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))
                                  else bool(v)).astype("boolean")
        elif col.startswith("cause_"):
            df[col] = pd.to_numeric(df[col], errors="coerce").fillna(0).astype("int64")
        elif col in TEXT_COLUMNS or col.endswith("_detail"):
            df[col] = df[col].map(lambda v: "" if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))
                                  else str(v))
        elif col in ("scene", "seed"):
            df[col] = pd.to_numeric(df[col], errors="coerce").astype("Int64")
        elif col in ("worker_pid", "run_scene"):
            df[col] = pd.to_numeric(df[col], errors="coerce").astype("Int64")
        elif df[col].dtype == object:
            try:
                df[col] = pd.to_numeric(df[col])
            except (ValueError, TypeError):
                df[col] = df[col].map(lambda v: "" if v is None else str(v))
    rest = sorted(c for c in df.columns if c not in RESULT_COLUMNS)
    return df[[*RESULT_COLUMNS, *rest]]


class ResultStore:
    """One results folder."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    # cells ------------------------------------------------------------------------------
    @property
    def cells_dir(self) -> Path:
        return self.root / "cells"

    def cell_path(self, cell_id: str) -> Path:
        return self.cells_dir / f"{cell_id}.parquet"

    def present(self) -> set[str]:
        """Ids of the cells with a results file (ok or error, final or not)."""
        if not self.cells_dir.is_dir():
            return set()
        return {p.stem for p in self.cells_dir.glob("*.parquet")}

    def finished(self) -> set[str]:
        """Ids of the cells whose result is final: ok, or an error of the cell itself. A crashed
        or timed-out cell (RETRY_ERROR_PREFIXES) and an unreadable cell file are not final."""
        done = set()
        for cell_id in self.present():
            try:
                row = pd.read_parquet(self.cell_path(cell_id), columns=["status", "error"])
            except Exception:  # noqa: BLE001 - a torn or foreign file: the cell runs again
                continue
            if len(row) == 1 and not is_retryable(row["status"].iloc[0], row["error"].iloc[0]):
                done.add(cell_id)
        return done

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the folder's lock for a run (FolderBusyError at once when another process holds it)."""
        from filelock import FileLock, Timeout

        path = self.root / LOCK_NAME
        lock = FileLock(str(path), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise FolderBusyError(one_line(f"{self.root}: another sncosim run is writing this folder (lock {path} "
                                           "held); wait for it to finish or choose another --out")) from None
        except OSError as e:
            raise ConfigError(one_line(f"{path}: cannot lock the results folder: {e.strerror or e}")) from None
        try:
            yield
        finally:
            lock.release()

    def write_cell(self, cell_id: str, row: dict) -> None:
        """One results row, atomically, without Parquet statistics and pandas/Arrow schema blobs
        (8 kB instead of 30 kB a cell); read_cell restores the dtypes with ``normalize``."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(normalize(pd.DataFrame([row])), preserve_index=False).replace_schema_metadata(None)
        atomic_write(self.cell_path(cell_id), lambda tmp: pq.write_table(
            table, tmp, compression="zstd", write_statistics=False, store_schema=False))

    def read_cell(self, cell_id: str) -> pd.DataFrame:
        return normalize(pd.read_parquet(self.cell_path(cell_id)))

    def assemble(self, cell_ids_in_order: list[str] | None = None) -> pd.DataFrame:
        """results.parquet from the cell files: the given cells (matrix order) or all present,
        sorted by (scenario, scene, planner, model, seed); written atomically and returned."""
        ids = cell_ids_in_order if cell_ids_in_order is not None else sorted(self.finished())
        frames = [self.read_cell(i) for i in ids if self.cell_path(i).is_file()]
        if frames:
            df = pd.concat([f for f in frames if not f.empty], ignore_index=True)
        else:
            df = pd.DataFrame(columns=list(RESULT_COLUMNS))
        df = normalize(df)
        if len(df):
            df = df.sort_values(list(SORT_COLUMNS), kind="stable").reset_index(drop=True)
        atomic_write_parquet(df, self.root / "results.parquet")
        return df

    def results(self) -> pd.DataFrame:
        """results.parquet (ConfigError naming it when absent or unreadable)."""
        from sncosim.report.scene_data import read_results

        return read_results(self.root)

    # manifest ---------------------------------------------------------------------------
    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def read_manifest(self) -> dict:
        if not self.manifest_path.is_file():
            return {}
        return json.loads(self.manifest_path.read_text())

    def write_manifest(self, manifest: dict) -> None:
        atomic_write_text(self.manifest_path, json.dumps(manifest, indent=2, sort_keys=True, default=str) + "\n")

    def start_manifest(self, *, matrix: dict, models: dict, cell_ids: list[str], executor: dict,
                       resume: bool) -> dict:
        """Write and return the manifest of a run that starts now (status 'running'); a resumed
        run keeps the first start time and appends this one to ``resumed``."""
        previous = self.read_manifest() if resume else {}
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "matrix": matrix,
            "models": models,
            "cells": len(cell_ids),
            "cell_ids": list(cell_ids),
            "executor": executor,
            "environment": environment(),
            "started": previous.get("started") or now_iso(),
            "resumed": [*previous.get("resumed", []), now_iso()] if resume and previous else [],
            "finished": None,
            "status": "running",
        }
        self.write_manifest(manifest)
        return manifest

    def finish_manifest(self, manifest: dict, status: str, results: pd.DataFrame) -> dict:
        """Write the manifest once the run ended (``status``: 'complete' or 'interrupted')."""
        manifest.update(finished=now_iso(), status=status, cells_finished=len(results),
                        cells_failed=int((results["status"] != "ok").sum()) if len(results) else 0)
        self.write_manifest(manifest)
        return manifest

    # maps -------------------------------------------------------------------------------
    def map_path(self, scenario: str) -> Path:
        return self.root / "maps" / f"{safe_name(scenario)}.json"

    def write_map(self, scenario: str, net_path: Path) -> None:
        """Lanes (centre line, width, car or not), crosswalks and junction shapes of a network."""
        path = self.map_path(scenario)
        if path.is_file():
            return
        from sncosim.sumo.network import load_roadmap

        rm = load_roadmap(str(net_path))

        def pts(a) -> list:
            return np.round(np.asarray(a, dtype=float)[:, :2], 2).tolist()

        data = {
            "network": net_path.name,
            "lanes": [
                {"id": lid, "w": round(float(lg.width), 2), "car": bool(lg.allows_car),
                 "internal": bool(lg.is_internal), "pts": pts(lg.centerline)}
                for lid, lg in sorted(rm.lanes.items())
            ],
            "crosswalks": [{"id": k, "pts": pts(v)} for k, v in sorted(rm.crosswalks.items())],
            "junctions": [{"id": k, "pts": pts(v)} for k, v in sorted(rm.junction_shapes.items()) if len(v) >= 3],
        }
        atomic_write_text(path, json.dumps(data, separators=(",", ":")))

    def read_map(self, scenario: str) -> dict | None:
        path = self.map_path(scenario)
        return json.loads(path.read_text()) if path.is_file() else None


def model_cards(models: tuple[str, ...], base: Path) -> dict:
    """Per checkpoint (as written, relative to ``base``): metadata from the checkpoint and a model
    card beside it (``<checkpoint>.card.json`` or ``<checkpoint stem>.json``), where readable; {}
    otherwise. The default checkpoint ('') is left out."""
    out = {}
    for m in models:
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


def _dist_version(name: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return ""


def git_commit() -> dict:
    """The sncosim source tree's commit and whether it had local changes ({} outside git)."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if commit.returncode != 0:
            return {}
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5)
        return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {}


def environment() -> dict:
    """Versions for the manifest."""
    return {
        "sncosim": _dist_version("sncosim"),
        "sumo": _dist_version("eclipse-sumo") or _dist_version("libsumo"),
        "libsumo": _dist_version("libsumo"),
        "torch": _dist_version("torch"),
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git": git_commit(),
        "argv": [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else [],
    }
