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


# ------------------------------------------------------------------ the defects of issue 10, one line each


def _main_one_line(capsys, argv: list[str]) -> str:
    from sncosim.cli import main

    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, (code, err)
    return err[0]


@pytest.mark.parametrize("extra, expected", [
    ("--timeout nan", "must be a finite number"),
    ("--timeout -1", "must be > 0"),
    ("--scene -1", "must be >= 0"),
    ("--scene 7", "--scene 7: no such scene"),
    ("--planner nope", "unknown planner 'nope'"),
])
def test_run_options_give_one_line(tmp_path, capsys, extra, expected):
    path = scenario(tmp_path, GOOD)
    argv = ["run", str(path), "--planner", "idm", "--out", str(tmp_path / "out"), *extra.split()]
    assert expected in _main_one_line(capsys, argv)
    assert not (tmp_path / "out").exists()  # nothing written for a refused input


@pytest.mark.parametrize("out, expected", [("afile", "a file of that name exists"), ("afile/below", "Not a directory"),
                                           ("", "must not be empty")])
def test_unusable_out_gives_one_line(tmp_path, capsys, out, expected):
    (tmp_path / "afile").write_text("x")
    path = scenario(tmp_path, GOOD)
    target = str(tmp_path / out) if out else ""
    assert expected in _main_one_line(capsys, ["run", str(path), "--planner", "idm", "--out", target])


@pytest.mark.parametrize("body, expected", [
    (b"", "is not a SUMO network (not well-formed XML"),
    (b"just text", "is not a SUMO network (not well-formed XML"),
    (NET.read_bytes()[:2000], "is not a SUMO network (not well-formed XML"),
    (b"<routes/>", "is not a SUMO network (root element <routes>"),
])
def test_a_file_that_is_no_network_gives_one_line(tmp_path, capsys, body, expected):
    (tmp_path / "bad.net.xml").write_bytes(body)
    path = scenario(tmp_path, GOOD.replace(str(NET), "bad.net.xml"))
    line = _main_one_line(capsys, ["run", str(path), "--planner", "idm", "--out", str(tmp_path / "out")])
    assert f"{path}: network: bad.net.xml {expected}" in line.replace("network: ", "network: ", 1), line


def test_symlink_loop_and_long_path_give_one_line(tmp_path, capsys):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    for ref, expected in (("a", "network: symlink loop: a"),
                          ("x" * 300, "network: cannot use the path: File name too long")):
        path = scenario(tmp_path, GOOD.replace(str(NET), ref))
        assert expected in _main_one_line(capsys, ["run", str(path), "--planner", "idm", "--out", str(tmp_path / "o")])


def test_broken_route_file_names_the_file(tmp_path, capsys):
    (tmp_path / "bad.rou.xml").write_text('<routes><vehicle id="x" depart=\n')
    path = scenario(tmp_path, GOOD.replace(str(ROUTES), "bad.rou.xml"))
    line = _main_one_line(capsys, ["run", str(path), "--planner", "idm", "--out", str(tmp_path / "o")])
    assert "route_files[0]: bad.rou.xml is not a SUMO route file" in line


def test_networks_build_unknown_name(capsys):
    assert "unknown network(s) 'nope'" in _main_one_line(capsys, ["networks", "build", "nope"])


def test_record_hours_must_be_positive(tmp_path, capsys):
    path = scenario(tmp_path, GOOD)
    line = _main_one_line(capsys, ["record", str(path), "--out", str(tmp_path / "d"), "--hours", "-1"])
    assert "--hours" in line and "must be > 0" in line


def test_report_on_a_corrupt_results_file(tmp_path, capsys):
    (tmp_path / "results.parquet").write_bytes(b"PAR1 not really")
    assert "unreadable results table (ArrowInvalid" in _main_one_line(capsys, ["report", str(tmp_path)])


def test_report_never_writes_or_reads_outside_the_folder(tmp_path, capsys):
    import pandas as pd

    from sncosim.runner.store import with_defaults

    res = tmp_path / "shared" / "res"
    res.mkdir(parents=True)
    row = with_defaults({"scenario": "t", "scene": 0, "scene_id": "t/000", "planner": "idm", "seed": 1,
                         "status": "ok", "cell": "../../../x", "trace": "t.parquet"})
    pd.DataFrame([row]).to_parquet(res / "results.parquet")
    assert "is not a plain cell id" in _main_one_line(capsys, ["report", str(res)])
    pd.DataFrame([{**row, "cell": "abc", "trace": "../../outside.parquet"}]).to_parquet(res / "results.parquet")
    assert "lies outside the results folder" in _main_one_line(capsys, ["report", str(res)])
    assert sorted(p.name for p in tmp_path.rglob("*") if not p.is_relative_to(res)) == ["shared"]
