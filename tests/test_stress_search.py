"""The failure search: its space and score (pure), and a small real search on a SUMO scene that
runs N cells through the executor and store and writes a scenario file whose scene reproduces
the best cell's row. (Until the adversary runtime is merged, only the warm-up changes a run.)"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sncosim.config import ConfigError
from sncosim.scenario import AdversarySpec, load_scenes
from sncosim.stress.search import (
    COLLISION_WEIGHT,
    ERROR_SCORE,
    Dimension,
    make_space,
    min_ttc,
    parse_param,
    row_score,
    run_search,
)

REPO = Path(__file__).resolve().parent.parent
EVENT_COLUMNS = ("collision", "close_call", "discomfort_braking", "passiveness", "off_route", "miles",
                 "close_call_detail", "collision_detail", "end_reason", "route_completion")


@pytest.fixture(scope="module")
def base():
    scene = load_scenes(REPO / "scenarios" / "intersection.toml")[0]
    return replace(scene, duration_s=4.0)


def test_parse_param():
    assert parse_param("decel=4:9") == Dimension("decel", 4.0, 9.0)
    for bad in ("decel", "decel=9:4", "=1:2", "x=1:nan"):
        with pytest.raises(ConfigError):
            parse_param(bad)


def test_score_orders_collisions_close_calls_and_ttc():
    ok = {"status": "ok", "collision": False, "close_call": False}
    crash = dict(ok, collision=True, close_call_detail="suppressed (min TTC 0.40 s)")
    close = dict(ok, close_call=True, close_call_detail="ttc at t=3 s (min distance 2 m, min TTC 1.20 s, x)")
    calm = dict(ok, close_call_detail="no close call (min TTC inf s)")
    tight = dict(calm, close_call_detail="no close call (min distance 3 m, min TTC 2.50 s, min headway 1 s)")
    err = {"status": "error", "collision": True}
    assert min_ttc(close) == 1.2 and math.isinf(min_ttc(calm)) and min_ttc(tight) == 2.5
    assert row_score(crash) < row_score(close) < row_score(tight) < row_score(calm) == ERROR_SCORE == row_score(err)
    assert row_score(crash) == pytest.approx(-COLLISION_WEIGHT + 0.04)


def test_space_maps_the_unit_box(base):
    with_adv = replace(base, adversaries=(AdversarySpec("red_light_runner", 0.5, None, "C", (("speed", 10.0),)),))
    space = make_space(with_adv, params=(Dimension("speed", 5.0, 15.0),), warmup_range_s=5.0)
    assert [d.name for d in space.dims] == ["warmup_offset_s", "intensity", "trigger_tta_s", "speed"]
    lo = space.scene(np.zeros(4), 7, "s")
    hi = space.scene(np.ones(4), 8, "s")
    assert (lo.index, lo.scenario, lo.warmup_s, hi.warmup_s) == (7, "s", base.warmup_s - 5, base.warmup_s + 5)
    (a,) = lo.adversaries
    assert (a.kind, a.intensity, a.trigger_tta_s, a.junction, a.params) == ("red_light_runner", 0.0, 0.5, "C",
                                                                            (("speed", 5.0),))
    assert hi.adversaries[0].intensity == 1.0 and hi.adversaries[0].params == (("speed", 15.0),)
    assert [d.name for d in make_space(base).dims] == ["warmup_offset_s"]  # no adversary: timing only
    with pytest.raises(ConfigError):
        make_space(base, kind="alien")
    with pytest.raises(ConfigError):
        make_space(base, params=(Dimension("speed", 1, 2),))


def test_search_runs_its_budget_and_reproduces_the_best(base, tmp_path):
    from sncosim.runner.cell import run_cell

    budget = 5
    r = run_search(base, "idm", tmp_path / "s", budget=budget, kind="red_light_runner", random_fraction=0.4,
                   executor="sequential", progress=False, keep=3)
    results = pd.read_parquet(r.results)
    table = pd.read_csv(tmp_path / "s" / "search.csv")
    assert len(results) == len(table) == len(r.evaluations) == budget
    assert (results["status"] == "ok").all() and results["scene"].nunique() == budget
    assert list(table["phase"]) == ["random"] * 2 + ["cma"] * 3
    assert table["warmup_s"].between(base.warmup_s - 8, base.warmup_s + 8).all()
    summary = json.loads(r.summary.read_text())
    assert summary["random"]["cells"] + summary["cma"]["cells"] == budget
    best = min(r.evaluations, key=lambda e: (e["score"], e["index"]))
    assert summary["best"]["index"] == best["index"]
    found = load_scenes(r.found)
    assert len(found) == 3
    s0 = found[0]
    assert (s0.warmup_s, s0.ego_route, s0.seed, s0.adversaries) == (best["scene"].warmup_s, base.ego_route, base.seed,
                                                                    best["scene"].adversaries)
    again = run_cell(s0, "idm", tmp_path / "rerun")
    want = results[results["scene"] == best["index"]].iloc[0]
    for col in EVENT_COLUMNS:
        assert again[col] == want[col], col


@pytest.mark.parametrize("extra, message", [
    (["--budget", "1"], "--budget must be >= 2"),
    (["--budget", "4", "--scene", "99"], "--scene 99"),
    (["--budget", "4", "--param", "speed"], "expected name=lo:hi"),
    (["--budget", "4", "--kind", "alien"], "--kind 'alien'"),
    (["--budget", "4", "--random-fraction", "0"], "--random-fraction"),
])
def test_cli_search_bad_input_is_one_line(tmp_path, capsys, extra, message):
    from sncosim.cli import main

    rc = main(["stress", "search", "--planner", "idm", "--scenario-base", str(REPO / "scenarios" / "intersection.toml"),
               "--out", str(tmp_path / "s"), "--kind", "cut_in", *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("sncosim: error: ") and "\n" not in err and message in err, err
    assert not (tmp_path / "s" / "results.parquet").exists()
