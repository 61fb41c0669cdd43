"""The cause-resolved fallback report (sncosim.report.fallback_causes): on a real tiny matrix run and
on hand-made decision frames whose answers are known."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from sncosim.report import fallback_causes as fc

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory) -> Path:
    """2 scenes x idm, idm+fallback and an ablation, 6 s each, on the shipped intersection."""
    pytest.importorskip("libsumo")
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import parse_matrix

    tmp = tmp_path_factory.mktemp("causes")
    from tests.test_matrix import scenario_file

    scenario_file(tmp, "s", duration_s=6.0, warmup_s=5.0, egos=2)
    spec = parse_matrix({"name": "c", "scenarios": ["s.toml"],
                         "planners": ["idm", "idm+fallback", "idm+fallback[no-collision]"]}, "c", tmp)
    run = run_matrix(spec, tmp / "out", executor="sequential", progress=False, report=True)
    assert run.failed == 0
    return tmp / "out"


def test_tables_add_up_to_the_traces(results_dir):
    from sncosim.report.scene_data import read_results

    df = read_results(results_dir)
    tables = fc.fallback_cause_tables(results_dir, df)
    assert tables is not None
    fb = df[df["planner"] != "idm"]
    dec = fc.read_decisions(results_dir, fb)
    assert set(dec["planner"]) == {"idm+fallback", "idm+fallback[no-collision]"}
    # one row per ego step of every fallback trace
    for r in fb.itertuples():
        ego = pd.read_parquet(results_dir / r.trace)
        assert (dec["cell"] == r.cell).sum() == (ego["kind"] == "ego").sum()
    replaced = dec[dec["decision"].isin(fc.ON_FALLBACK)]
    fam = tables["families"]
    assert int(fam["steps"].sum()) == len(replaced)
    # the fallback fraction of each cell is its replaced steps over its steps
    for r in fb.itertuples():
        d = dec[dec["cell"] == r.cell]
        assert d["decision"].isin(fc.ON_FALLBACK).mean() == pytest.approx(r.fallback_fraction, abs=1e-9)
    causes = tables["causes"]
    n_failed = dec["failed_checks"].str.split(",").explode().replace("", pd.NA).dropna()
    assert int(causes["steps"].sum()) == len(n_failed)
    # the ablation without collision checks never fails a collision cause
    abl = causes[causes["planner"] == "idm+fallback[no-collision]"]
    assert not abl["cause"].isin(["collision_agent", "ttc", "headway", "unsafe_distance"]).any()
    html = (results_dir / "report.html").read_text()
    assert "Which candidate family won" in html or fam.empty


def _decisions(rows):
    return pd.DataFrame(rows, columns=["cell", "scenario", "scene_id", "planner", "step", "time", "decision",
                                       "failed_checks", "candidate"])


def test_needed_and_event_attribution_on_known_frames():
    df = pd.DataFrame([
        {"cell": "b1", "scenario": "x", "scene_id": "x/000", "planner": "ml", "status": "ok", "collision": True,
         "collision_at_fault": True, "discomfort_braking": False, "discomfort_braking_time": float("nan"),
         "passiveness": False, "passiveness_time": float("nan"), "fallback_fraction": float("nan"),
         "duration_s": 1.0},
        {"cell": "b2", "scenario": "x", "scene_id": "x/001", "planner": "ml", "status": "ok", "collision": False,
         "collision_at_fault": False, "discomfort_braking": True, "discomfort_braking_time": 0.1,
         "passiveness": False, "passiveness_time": float("nan"), "fallback_fraction": float("nan"),
         "duration_s": 1.0},
        {"cell": "f1", "scenario": "x", "scene_id": "x/000", "planner": "ml+fallback", "status": "ok",
         "collision": False, "collision_at_fault": False, "discomfort_braking": True,
         "discomfort_braking_time": 0.3, "passiveness": False, "passiveness_time": float("nan"),
         "fallback_fraction": 0.5, "duration_s": 1.0},
        {"cell": "f2", "scenario": "x", "scene_id": "x/001", "planner": "ml+fallback", "status": "ok",
         "collision": False, "collision_at_fault": False, "discomfort_braking": True,
         "discomfort_braking_time": 0.1, "passiveness": False, "passiveness_time": float("nan"),
         "fallback_fraction": 0.0, "duration_s": 1.0},
    ])
    dec = _decisions([
        ("f1", "x", "x/000", "ml+fallback", 0, 0.0, "feasible", "", ""),
        ("f1", "x", "x/000", "ml+fallback", 1, 0.1, "fallback", "ttc,headway", "comfort_stop"),
        ("f1", "x", "x/000", "ml+fallback", 2, 0.2, "emergency", "collision_agent", "emergency_stop"),
        ("f1", "x", "x/000", "ml+fallback", 3, 0.3, "feasible", "", ""),
        ("f2", "x", "x/001", "ml+fallback", 0, 0.0, "feasible", "", ""),
        ("f2", "x", "x/001", "ml+fallback", 1, 0.1, "feasible", "", ""),
    ])
    needed = fc.needed_table(df, dec).set_index("cause")
    assert needed.loc["collision_agent", "needed"] == 1 and needed.loc["ttc", "scenes"] == 1
    fam = fc.family_table(dec).set_index("family")
    assert fam.loc["comfort_stop", "steps"] == 1 and fam.loc["emergency_stop", "decision"] == "emergency"
    attr = fc.event_attribution(df, dec).set_index("scene_id")
    assert attr.loc["x/000", "on_fallback"] == 2 and not attr.loc["x/000", "base_had_it"]
    assert attr.loc["x/001", "on_fallback"] == 0 and bool(attr.loc["x/001", "base_had_it"])
    summary = fc.event_summary(fc.event_attribution(df, dec)).iloc[0]
    assert (summary["events"], summary["after_fallback"], summary["base_had_it"]) == (2, 1, 1)


def test_needed_counts_an_event_that_could_not_be_computed_as_absent():
    # results read back from Parquet hold nullable booleans; an ok base row may carry NA
    df = pd.DataFrame([
        {"cell": "b1", "scenario": "x", "scene_id": "x/000", "planner": "ml", "status": "ok",
         "collision": True, "collision_at_fault": None},
        {"cell": "f1", "scenario": "x", "scene_id": "x/000", "planner": "ml+fallback", "status": "ok",
         "collision": False, "collision_at_fault": False},
    ]).astype({"collision": "boolean", "collision_at_fault": "boolean"})
    dec = _decisions([("f1", "x", "x/000", "ml+fallback", 0, 0.0, "fallback", "ttc", "comfort_stop")])
    needed = fc.needed_table(df, dec).set_index("cause")
    assert needed.loc["ttc", "needed"] == 0 and needed.loc["ttc", "needed_any"] == 1
