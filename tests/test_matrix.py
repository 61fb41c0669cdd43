"""Matrix spec, executors and the results store (real SUMO, tiny scenes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from sncosim.config import ConfigError
from sncosim.runner.matrix import run_matrix
from sncosim.runner.progress import Progress
from sncosim.runner.spec import Cell, expand_cells, load_matrix, parse_matrix

pytest.importorskip("libsumo")

REPO = Path(__file__).resolve().parent.parent
NET = REPO / "networks" / "intersection" / "intersection.net.xml"
ROU = REPO / "networks" / "intersection" / "intersection.rou.xml"
VOLATILE = ["wall_s", "cell_wall_s", "worker_pid", "peak_rss_mb"]


def scenario_file(folder: Path, name: str, duration_s: float = 2.0, warmup_s: float = 5.0,
                  routes: str | None = None, egos: int = 2) -> Path:
    """A tiny scenario on the shipped intersection network."""
    ego_routes = [["W_in", "E_out"], ["S_in", "W_out"], ["N_in", "W_out"], ["N_in", "S_out"]][:egos]
    text = (f'name = "{name}"\nnetwork = "{NET}"\nroute_files = ["{routes or ROU}"]\nseeds = [1]\n'
            f"warmup_s = {warmup_s}\nduration_s = {duration_s}\n")
    text += "".join(f"[[ego]]\nroute = {json.dumps(r)}\n" for r in ego_routes)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def matrix_file(folder: Path, body: str, name: str = "m.toml") -> Path:
    path = folder / name
    path.write_text(body)
    return path


def stable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in VOLATILE if c in df]).reset_index(drop=True)


# ------------------------------------------------------------------ spec


@pytest.mark.parametrize(
    "body, key",
    [
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\nwokers = 2\n', "wokers"),
        ('name = "m"\nscenarios = "s.toml"\nplanners = ["idm"]\n', "scenarios"),
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm", 3]\n', "planners[1]"),
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["nope"]\n', "planners[0]"),
        ('name = "m"\nscenarios = ["missing.toml"]\nplanners = ["idm"]\n', "scenarios[0]"),
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\nseeds = [1.5]\n', "seeds[0]"),
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\ntimeout_s = "5"\n', "timeout_s"),
        ('name = "m"\nscenarios = ["s.toml"]\nplanners = ["ml"]\nmodels = ["none.pt"]\n', "models[0]"),
        ('scenarios = ["s.toml"]\nplanners = ["idm"]\n', "name"),
    ],
)
def test_spec_errors_name_file_and_key(tmp_path, body, key):
    scenario_file(tmp_path, "s")
    path = matrix_file(tmp_path, body)
    with pytest.raises(ConfigError) as e:
        load_matrix(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: {key}:") and "\n" not in msg


def test_cells_models_apply_to_model_planners_only(tmp_path):
    scenario_file(tmp_path, "s", egos=2)
    (tmp_path / "a.pt").write_bytes(b"x")
    (tmp_path / "b.pt").write_bytes(b"x")
    spec = load_matrix(matrix_file(tmp_path, 'name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm", "ml", '
                                   '"ml+fallback"]\nmodels = ["a.pt", "b.pt"]\nseeds = [3, 4]\nscenes = [0, 3]\n'))
    cells = expand_cells(spec)
    # scenes 0 and 3 of 2 egos x 2 seeds; idm once, ml and ml+fallback once per model
    assert len(cells) == 2 * (1 + 2 + 2)
    assert [c.key for c in cells] == sorted(c.key for c in cells)
    assert {c.model for c in cells if c.planner == "idm"} == {""}
    assert {c.model for c in cells if c.planner == "ml+fallback"} == {"a.pt", "b.pt"}
    assert {c.scene.seed for c in cells} == {3, 4}
    assert len({c.cell_id for c in cells}) == len(cells)
    assert all(Path(c.model_path).is_absolute() for c in cells if c.model)


def test_cell_id_depends_on_what_changes_the_result(tmp_path):
    scenario_file(tmp_path, "s", egos=1)
    base = 'name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\n'
    a = expand_cells(parse_matrix({"name": "m", "scenarios": ["s.toml"], "planners": ["idm"]}, "x", tmp_path))
    b = expand_cells(load_matrix(matrix_file(tmp_path, base + "duration_s = 9.0\n")))
    c = expand_cells(load_matrix(matrix_file(tmp_path, base, name="m2.toml")))
    assert isinstance(a[0], Cell) and a[0].cell_id != b[0].cell_id and a[0].cell_id == c[0].cell_id


def test_progress_line_counts_and_eta():
    class Sink:
        def __init__(self):
            self.text = ""

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    sink = Sink()
    p = Progress(10, skipped=2, stream=sink, min_interval_s=0)
    for ok in (True, True, True, False):
        p.cell_finished(ok)
    p.set_running(2)
    p.close()
    lines = sink.text.splitlines()
    assert "6/10 cells, ok 3 failed 1 running 2 skipped 2" in lines[-1] and "ETA" in lines[-1]
    assert "\r" not in sink.text  # not a terminal: one line per update, no redraws


def test_executor_registry():
    from sncosim.runner.executors import EXECUTORS, ExecutorError, make_executor

    assert set(EXECUTORS) == {"local", "sequential", "ray"}
    with pytest.raises(ExecutorError, match="--executor slurm: unknown executor"):
        make_executor("slurm")
    assert make_executor("sequential").workers == 1 and make_executor("local", workers=3).workers == 3


# ------------------------------------------------------------------ runs


def _cli(*args: str, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "sncosim.cli", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)


def test_resume_after_kill_gives_the_same_results(tmp_path):
    scenario_file(tmp_path, "s", egos=4, duration_s=2.0)
    mpath = matrix_file(tmp_path, 'name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm", "expert"]\n')
    spec = load_matrix(mpath)
    n = len(expand_cells(spec))
    # reference: uninterrupted, in this process, sequential executor
    ref = run_matrix(spec, tmp_path / "ref", executor="sequential", progress=False, report=False)
    assert ref.failed == 0 and len(ref.results) == n == 8

    out = tmp_path / "killed"
    proc = _cli("matrix", str(mpath), "--out", str(out), "--workers", "2", "--no-report")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((out / "cells").glob("*.parquet")):
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its workers, mid-matrix
    proc.wait(10)
    done_before = len(list((out / "cells").glob("*.parquet")))
    assert 1 <= done_before < n
    assert not (out / "results.parquet").exists() or len(pd.read_parquet(out / "results.parquet")) < n

    again = _cli("matrix", str(mpath), "--out", str(out), "--workers", "2")  # without --resume: refused
    assert again.wait(60) == 2 and "--resume" in again.stderr.read()
    resumed = _cli("matrix", str(mpath), "--out", str(out), "--workers", "2", "--resume", "--no-report")
    _, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    assert f"skipped {done_before}" in err
    got = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(stable(got), stable(ref.results))  # same seeds -> same results
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["resumed"] and manifest["cells"] == n
    assert manifest["environment"]["sumo"] and "matrix" in manifest
    # traces equal too, and every stored path is relative
    for t in got["trace"]:
        assert not Path(t).is_absolute()
        pd.testing.assert_frame_equal(pd.read_parquet(out / t), pd.read_parquet(tmp_path / "ref" / t))
    assert not Path(manifest["matrix"]["file"]).is_absolute()
    assert not any(Path(f).is_absolute() for f in manifest["matrix"]["scenario_files"].values())


def test_failing_and_timed_out_cells_are_recorded_and_the_rest_finish(tmp_path):
    # well-formed (the loader checks that), but SUMO refuses it: the route names an edge the network lacks
    (tmp_path / "bad.rou.xml").write_text('<routes><vehicle id="x" depart="0"><route edges="nowhere"/>'
                                          '</vehicle></routes>\n')
    scenario_file(tmp_path, "fast", egos=1, duration_s=1.0)
    scenario_file(tmp_path, "slow", egos=1, duration_s=25.0, warmup_s=3600.0)  # ~12 s of SUMO warm-up
    scenario_file(tmp_path, "broken", egos=1, routes=str(tmp_path / "bad.rou.xml"))
    mpath = matrix_file(tmp_path, 'name = "m"\nscenarios = ["fast.toml", "slow.toml", "broken.toml"]\n'
                                  'planners = ["idm"]\ntimeout_s = 5.0\n')
    run = run_matrix(load_matrix(mpath), tmp_path / "out", workers=2, progress=False, report=False)
    df = run.results.set_index("scenario")
    assert run.failed == 2 and len(df) == 3
    assert df.loc["fast", "status"] == "ok" and df.loc["fast", "trace"]
    assert df.loc["slow", "status"] == "error" and df.loc["slow", "error"].startswith("timeout")
    assert df.loc["broken", "status"] == "error" and "SUMO could not start" in df.loc["broken", "error"]
    assert (tmp_path / "out" / "cells").is_dir() and len(list((tmp_path / "out" / "cells").iterdir())) == 3


def test_sequential_timeout(tmp_path):
    scenario_file(tmp_path, "slow", egos=1, duration_s=25.0, warmup_s=3000.0)  # ~10 s of SUMO warm-up
    spec = parse_matrix({"name": "m", "scenarios": ["slow.toml"], "planners": ["idm"]}, "m", tmp_path)
    run = run_matrix(spec, tmp_path / "out", executor="sequential", timeout_s=0.5, progress=False, report=False)
    row = run.results.iloc[0]
    assert row["status"] == "error" and row["error"].startswith("timeout"), row["error"]


def test_cli_user_errors_exit_2(tmp_path, capsys):
    from sncosim.cli import main

    scenario_file(tmp_path, "s", egos=1)
    bad = matrix_file(tmp_path, 'name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\nbogus = 1\n', "bad.toml")
    assert main(["matrix", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    try:
        import ray  # noqa: F401
    except ImportError:
        good = matrix_file(tmp_path, 'name = "m"\nscenarios = ["s.toml"]\nplanners = ["idm"]\n', "good.toml")
        assert main(["matrix", str(good), "--out", str(tmp_path / "o"), "--executor", "ray"]) == 2
        err = capsys.readouterr().err
        assert "ray is not installed" in err and err.strip().count("\n") == 0


def test_ray_executor(tmp_path):
    pytest.importorskip("ray")
    scenario_file(tmp_path, "s", egos=2, duration_s=1.0)
    spec = parse_matrix({"name": "m", "scenarios": ["s.toml"], "planners": ["idm"]}, "m", tmp_path)
    run = run_matrix(spec, tmp_path / "ray", executor="ray", workers=2, progress=False, report=False)
    seq = run_matrix(spec, tmp_path / "seq", executor="sequential", progress=False, report=False)
    pd.testing.assert_frame_equal(stable(run.results), stable(seq.results))


def test_run_scene_maps_seed_overrides_back_to_the_scenario_file(tmp_path):
    from sncosim.scenario import load_scenes

    shipped = REPO / "scenarios" / "intersection.toml"
    spec = parse_matrix({"name": "m", "scenarios": [str(shipped)], "planners": ["idm"], "seeds": [2, 9]}, "m",
                        tmp_path)
    original = load_scenes(shipped)
    cells = expand_cells(spec)
    for c in cells:
        if c.scene.seed == 9:
            assert c.run_scene == -1
        else:
            o = original[c.run_scene]
            assert (o.seed, o.ego_route) == (c.scene.seed, c.scene.ego_route)
    timed = parse_matrix({"name": "m", "scenarios": [str(shipped)], "planners": ["idm"], "duration_s": 3.0}, "m",
                         tmp_path)
    assert {c.run_scene for c in expand_cells(timed)} == {-1}


def test_checkpoints_get_their_own_traces_and_share_the_reference(tmp_path):
    scenario_file(tmp_path, "s", egos=1, duration_s=1.0)
    (tmp_path / "a.pt").write_bytes(b"not read by idm")
    spec = parse_matrix({"name": "m", "scenarios": ["s.toml"], "planners": ["idm"], "models": ["", "a.pt"],
                         "model_planners": ["idm"]}, "m", tmp_path)
    out = tmp_path / "out"
    run = run_matrix(spec, out, executor="sequential", progress=False, report=True)
    df = run.results
    assert run.failed == 0 and list(df["model"]) == ["", "a.pt"]
    assert df["trace"].nunique() == 2 and all((out / t).is_file() for t in df["trace"])
    assert df["trace"].iloc[1].startswith("models/") and (out / "reference").is_dir()
    assert "data-fig3='collision'" in (out / "report.html").read_text()


def test_executors_start_expert_cells_first(tmp_path):
    from sncosim.runner.executors.base import run_order
    from sncosim.runner.task import task_for

    scenario_file(tmp_path, "s", egos=2)
    spec = parse_matrix({"name": "m", "scenarios": ["s.toml"], "planners": ["idm", "expert", "idm+fallback"]}, "m",
                        tmp_path)
    tasks = [task_for(c, tmp_path) for c in expand_cells(spec)]
    order = run_order(tasks)
    assert [t.planner for t in order] == ["expert", "expert", "idm", "idm+fallback", "idm", "idm+fallback"]
    assert [t.cell_id for t in order if t.planner != "expert"] == [t.cell_id for t in tasks if t.planner != "expert"]


def test_expert_cell_writes_the_reference_the_other_planners_read(tmp_path):
    import numpy as np

    from sncosim.runner.cell import reference_ego, run_cell
    from sncosim.runner.store import reference_path
    from sncosim.scenario import load_scenes

    scene = load_scenes(scenario_file(tmp_path, "s", egos=1))[0]
    shared, alone = tmp_path / "shared", tmp_path / "alone"
    run_cell(scene, "expert", shared)
    assert (shared / reference_path(scene)).is_file()
    np.testing.assert_array_equal(reference_ego(scene, shared), reference_ego(scene, alone))  # alone: a fresh run
    a, b = run_cell(scene, "idm", shared), run_cell(scene, "idm", alone)
    pd.testing.assert_series_equal(pd.Series(a).drop("wall_s"), pd.Series(b).drop("wall_s"))
