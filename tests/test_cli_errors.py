"""Bad input gets one clear line naming the file and the field, and exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NET = ROOT / "networks" / "intersection" / "intersection.net.xml"
ROUTES = ROOT / "networks" / "intersection" / "intersection.rou.xml"


def run_cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sncosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


def scenario(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(body)
    return p


GOOD = f'''name = "t"
network = "{NET}"
route_files = ["{ROUTES}"]
warmup_s = 5.0
duration_s = 2.0
[[ego]]
route = ["W_in", "E_out"]
'''


@pytest.mark.parametrize(
    "body, expected",
    [
        (GOOD.replace(str(NET), "/nope/missing.net.xml"), "network: file not found"),
        ("name = \"t\"\nnetwork = [unclosed", "malformed TOML"),
        (GOOD + "colour = 'red'\n", "colour: unknown key"),
        (GOOD.replace("duration_s = 2.0", "duration_s = 'long'"), "duration_s: expected number, got str"),
        (GOOD.replace('route = ["W_in", "E_out"]', 'route = ["W_in", "N_out", "E_out"]'), "ego[0].route: impossible"),
        (GOOD.replace('route = ["W_in", "E_out"]', 'route = ["W_in", "nowhere"]'), "ego[0].route"),
    ],
)
def test_bad_scenario_gives_one_line_and_exit_2(tmp_path, body, expected):
    path = scenario(tmp_path, body)
    res = run_cli("run", str(path), "--planner", "idm", "--out", str(tmp_path / "out"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0] and expected in lines[0], lines[0]


def test_unknown_planner(tmp_path):
    path = scenario(tmp_path, GOOD)
    res = run_cli("run", str(path), "--planner", "teleporter", "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "unknown planner 'teleporter'" in res.stderr


def test_missing_scenario_file(tmp_path):
    res = run_cli("run", str(tmp_path / "none.toml"), "--planner", "idm", "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "none.toml: file not found" in res.stderr


def test_good_run_writes_results_and_traces(tmp_path):
    import pandas as pd

    path = scenario(tmp_path, GOOD)
    res = run_cli("run", str(path), "--planner", "idm", "--out", str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    for col in ("scenario", "scene", "planner", "seed", "status", "error", "miles", "duration_s", "collision",
                "close_call", "discomfort_braking", "passiveness", "off_route", "fallback_fraction"):
        assert col in df.columns
    assert df["status"].tolist() == ["ok"]
    from sncosim.runner.store import CELL_COLUMNS

    assert not set(CELL_COLUMNS) & set(df.columns)  # a run is no matrix: no cell bookkeeping columns
    trace = pd.read_parquet(tmp_path / "out" / df["trace"].iloc[0])
    assert {"time", "id", "kind", "x", "y", "heading", "speed", "length", "width"} <= set(trace.columns)
    assert (trace["kind"] == "ego").sum() == 20
    assert "collision" in res.stdout  # the summary table


@pytest.mark.parametrize(
    "content, expected",
    [
        (b'name = "caf\xe9"\n', "not UTF-8 text"),
        (("a = " + "[" * 3000 + "]" * 3000 + "\n").encode(), "malformed TOML"),
        (GOOD.replace("duration_s = 2.0", "duration_s = inf").encode(), "duration_s: must be a finite number"),
        (GOOD.replace("warmup_s = 5.0", "step_s = 5.0").encode(), "step_s: must be <= 1"),
    ],
)
def test_unreadable_or_out_of_range_scenario_gives_one_line(tmp_path, content, expected):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    res = run_cli("run", str(path), "--planner", "idm", "--out", str(tmp_path / "out"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and expected in lines[0], res.stderr


def test_bad_matrix_gives_one_line(tmp_path):
    path = tmp_path / "m.toml"
    path.write_bytes(b'name = "m"\nscenarios = ["../x.toml"]\nplanners = ["idm"]\nseeds = [1.5]\n')
    res = run_cli("matrix", str(path), "--out", str(tmp_path / "out"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{path}: scenarios[0]: file not found" in lines[0], res.stderr
