"""A matrix run survives kill -9 (main process or a worker) and SIGINT: `--resume` finishes it
and the final results.parquet equals an uninterrupted run (wall-clock columns aside); crashed
cells are retried; a second matrix process on the same folder is refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from sncosim.runner.store import ResultStore, is_retryable
from tests.test_matrix import VOLATILE, scenario_file

ROOT = Path(__file__).resolve().parent.parent
WAIT_S = 120.0  # s, the most a step of these tests waits for the matrix


def _matrix(folder: Path) -> Path:
    scenario_file(folder, "tiny", duration_s=1.0, warmup_s=2.0, egos=3)
    path = folder / "m.toml"
    path.write_text('name = "m"\nscenarios = ["tiny.toml"]\nplanners = ["idm", "expert"]\n')
    return path


def _start(matrix: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sncosim.cli", "matrix", str(matrix), "--out", str(out),
                             "--workers", "2", "--no-report", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    _, err = proc.communicate(timeout=WAIT_S)
    return proc.returncode, err


def _wait_for(cond, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > WAIT_S:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _cells(out: Path) -> int:
    return len(list((out / "cells").glob("*.parquet"))) if (out / "cells").is_dir() else 0


def _workers(pid: int) -> list[int]:
    """Live cell workers of ``pid`` (spawned children; not multiprocessing's resource tracker)."""
    out = []
    for kid in _children(pid):
        try:
            cmdline = Path(f"/proc/{kid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline:
            out.append(kid)
    return out


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (from /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                kids.append(int(entry.name))
    return kids


def _stable(out: Path) -> pd.DataFrame:
    df = pd.read_parquet(out / "results.parquet")
    return df.drop(columns=[c for c in VOLATILE if c in df]).reset_index(drop=True)


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    folder = tmp_path_factory.mktemp("baseline")
    matrix = _matrix(folder)
    code, err = _finish(_start(matrix, folder / "out"))
    assert code == 0, err
    df = _stable(folder / "out")
    assert len(df) == 6 and (df["status"] == "ok").all()
    return df


def _resume_and_compare(matrix: Path, out: Path, baseline: pd.DataFrame) -> None:
    code, err = _finish(_start(matrix, out, "--resume"))
    assert code == 0, err
    pd.testing.assert_frame_equal(_stable(out), baseline)


@pytest.mark.slow
def test_kill_9_of_the_main_process_then_resume(tmp_path, baseline):
    matrix = _matrix(tmp_path)
    proc = _start(matrix, tmp_path / "out")
    _wait_for(lambda: _cells(tmp_path / "out") >= 1 or proc.poll() is not None, "the first cell")
    proc.kill()  # SIGKILL: no handler runs, results.parquet is not assembled, the lock dies with the process
    proc.communicate(timeout=WAIT_S)
    assert _cells(tmp_path / "out") < 6 or proc.returncode == 0
    _resume_and_compare(matrix, tmp_path / "out", baseline)


@pytest.mark.slow
def test_kill_9_of_a_worker_is_retried_on_resume(tmp_path, baseline):
    matrix = _matrix(tmp_path)
    out = tmp_path / "out"
    proc = _start(matrix, out)
    # once the first cell is in, the workers are busy with the next ones (a cell takes ~1 s, the gap
    # ~ms); both are killed, so at least one dies with a cell in hand. One caught idle between cells
    # is replaced and its next cell runs on the new worker; on a loaded machine both were once caught
    # idle, so the replacements are killed too (three rounds, 0.3 s apart: each has a cell by then).
    _wait_for(lambda: _cells(out) >= 1 and _workers(proc.pid), "the first cell")
    for _ in range(3):
        for pid in _workers(proc.pid):
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.3)
        if proc.poll() is not None:
            break
    code, err = _finish(proc)
    df = pd.read_parquet(out / "results.parquet")
    died = df[df["error"].str.startswith("worker died")]
    assert code == 1 and len(died) >= 1, (code, err, df[["status", "error"]])
    assert is_retryable("error", died["error"].iloc[0])
    assert ResultStore(out).finished() < ResultStore(out).present()  # the crashed cell is not final
    _resume_and_compare(matrix, out, baseline)


@pytest.mark.slow
def test_sigint_then_resume(tmp_path, baseline):
    matrix = _matrix(tmp_path)
    proc = _start(matrix, tmp_path / "out")
    _wait_for(lambda: _cells(tmp_path / "out") >= 1 or proc.poll() is not None, "the first cell")
    proc.send_signal(signal.SIGINT)
    code, err = _finish(proc)
    assert code in (130, 0), err  # 0: it had just finished
    assert (tmp_path / "out" / "results.parquet").is_file()  # what finished is assembled on the way out
    _resume_and_compare(matrix, tmp_path / "out", baseline)


@pytest.mark.slow
def test_a_second_matrix_on_the_same_folder_is_refused(tmp_path, baseline):
    matrix = _matrix(tmp_path)
    out = tmp_path / "out"
    first = _start(matrix, out)
    _wait_for(lambda: (out / "manifest.json").is_file() or first.poll() is not None, "the first run to start")
    second = _start(matrix, out, "--resume")
    code2, err2 = _finish(second)
    code1, err1 = _finish(first)
    lines = err2.strip().splitlines()
    assert code2 == 2 and len(lines) == 1 and "another sncosim run is writing this folder" in lines[0], err2
    assert code1 == 0, err1
    pd.testing.assert_frame_equal(_stable(out), baseline)


def test_finished_cells_exclude_crashes_and_timeouts(tmp_path):
    from sncosim.runner.store import error_row
    from sncosim.scenario import load_scenes

    scene = load_scenes(scenario_file(tmp_path, "s", egos=1))[0]
    store = ResultStore(tmp_path / "out")
    rows = {"ok": {**error_row(scene, "idm", "", ""), "status": "ok"},
            "user": error_row(scene, "idm", "", "RouteError: impossible route"),
            "died": error_row(scene, "idm", "", "worker died (exit code -9)"),
            "late": error_row(scene, "idm", "", "timeout: cell ran past its timeout of 5 s")}
    for cell_id, row in rows.items():
        store.write_cell(cell_id, row)
    store.cells_dir.joinpath("torn.parquet").write_bytes(b"PAR1 torn")
    assert store.present() == {"ok", "user", "died", "late", "torn"}
    assert store.finished() == {"ok", "user"}


def test_lock_is_exclusive_and_released(tmp_path):
    from sncosim.runner.store import FolderBusyError

    store = ResultStore(tmp_path)
    with store.lock():
        with pytest.raises(FolderBusyError, match="another sncosim run"):
            with ResultStore(tmp_path).lock():
                pass
    with store.lock():  # released
        pass


def test_a_worker_dead_before_its_cell_arrives_refuses_it():
    """A worker that dies while idle (between cells) makes ``submit`` return False instead of
    raising BrokenPipeError, so the pool can hand the cell to a fresh worker."""
    import multiprocessing as mp

    from sncosim.runner.executors.local import _Worker

    worker = _Worker(mp.get_context("spawn"))
    try:
        assert worker.conn.poll(WAIT_S) and worker.conn.recv() == "ready"
        worker.proc.kill()
        worker.proc.join(WAIT_S)
        assert worker.submit(object()) is False and worker.task is None
    finally:
        worker.stop(kill=True)
