"""sncosim/tracefile.py: the compact trace and plans files (format 2) read back as the frames the
runner built, within float32 precision, and the events scored from a stored trace equal the
events scored from memory."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sncosim import tracefile as T

REPO = Path(__file__).resolve().parent.parent
POSITION_TOLERANCE_M = 2**-15  # half a float32 ulp for an offset below 1024 m from the origin (31 µm)
EVENTS = ("collision", "collision_agent", "collision_static", "collision_kerb", "collision_at_fault", "close_call",
          "discomfort_braking", "passiveness", "off_route")


def _sorted(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values(["step", "kind", "id"], kind="stable").reset_index(drop=True)


def _assert_close(want: pd.DataFrame, got: pd.DataFrame) -> dict:
    """Same columns, dtypes kind, missing values and strings; returns the max error per float column."""
    assert list(want.columns) == list(got.columns)
    assert len(want) == len(got)
    err = {}
    for col in want.columns:
        a, b = want[col], got[col]
        assert (a.isna().to_numpy() == b.isna().to_numpy()).all(), col
        if a.dtype.kind == "f":
            assert b.dtype == np.float64, col
            err[col] = float(np.nanmax(np.abs(a.to_numpy() - b.to_numpy()))) if a.notna().any() else 0.0
        elif a.dtype.kind in "iu":
            assert (a.to_numpy() == b.to_numpy()).all(), col
        else:
            assert a.fillna("").astype(str).tolist() == b.fillna("").astype(str).tolist(), col
    return err


def test_a_plain_format_1_file_is_read_as_it_is(tmp_path):
    df = pd.DataFrame({"step": [1, 0], "time": [0.1, 0.0], "id": ["ego", "ego"], "kind": ["ego", "ego"],
                       "x": [1000.25, 1000.5], "y": [2.0, 3.0]})
    df.to_parquet(tmp_path / "old.parquet", index=False)
    got = T.read_trace(tmp_path / "old.parquet")
    assert got["x"].tolist() == [1000.5, 1000.25] and got["step"].tolist() == [0, 1]
    assert T.file_meta(tmp_path / "old.parquet") == {}


def test_far_from_the_origin_positions_stay_exact_to_float32_of_the_offset(tmp_path):
    """A network far from (0, 0) (UTM-like coordinates): absolute float32 would lose 0.25 m there."""
    n = 50
    x = 512_345.678 + np.cumsum(np.full(n, 1.234567))
    ego = pd.DataFrame({"step": np.arange(n), "time": np.arange(n) * 0.1, "id": "ego", "kind": "ego", "x": x,
                        "y": 4_876_543.21 + 0.01 * np.arange(n), "speed": 12.3456789, "decision": "",
                        "signal_distance": np.nan})
    car = ego.assign(id="veh0", kind="car", x=x + 20.0, time=np.nan, decision=np.nan)
    df = pd.concat([ego, car], ignore_index=True)
    T.write_trace(df, tmp_path / "t.parquet")
    assert T.file_meta(tmp_path / "t.parquet")["format"] == T.FORMAT
    got = T.read_trace(tmp_path / "t.parquet")
    want = _sorted(df.assign(time=np.tile(np.arange(n) * 0.1, 2), decision=df["decision"]))
    err = _assert_close(want, got)
    assert err["x"] < POSITION_TOLERANCE_M and err["y"] < POSITION_TOLERANCE_M
    assert err["time"] == 0.0


@pytest.fixture(scope="module")
def real_cells(tmp_path_factory):
    """Two real cells with events (tests/data/golden.json: ml's kerb collision on intersection scene 0,
    idm-redlight's collision and discomfort braking on intersection_redlight scene 0; until s18 idm
    on arterial scene 8, whose kerb contact the tracker caused), their episodes and stored traces."""
    pytest.importorskip("libsumo")
    from sncosim.planners.registry import make_planner
    from sncosim.runner.cell import plans_frame, trace_frame
    from sncosim.runner.episode import run_episode
    from sncosim.scenario import load_scenes

    out = tmp_path_factory.mktemp("cells")
    cells = []
    for scenario, index, planner in (("intersection", 0, "ml"), ("intersection_redlight", 0, "idm-redlight")):
        scene = load_scenes(REPO / "scenarios" / f"{scenario}.toml")[index]
        ep = run_episode(scene, make_planner(planner), keep_plans=True)
        tr, pl = trace_frame(ep), plans_frame(ep)
        T.write_trace(tr, out / f"{scenario}-{planner}.trace.parquet")
        T.write_plans(pl, out / f"{scenario}-{planner}.plans.parquet")
        tr.to_parquet(out / f"{scenario}-{planner}.f64.parquet", index=False, compression="zstd")
        cells.append((ep, tr, pl, out / f"{scenario}-{planner}"))
    return cells


def test_real_traces_and_plans_read_back_within_float32(real_cells):
    for _, tr, pl, stem in real_cells:
        back = T.read_trace(f"{stem}.trace.parquet")
        err = _assert_close(_sorted(tr), back)
        by_step = T.read_trace(f"{stem}.trace.parquet", order="step")  # the report's cheaper order
        assert (np.diff(by_step["step"].to_numpy()) >= 0).all()
        pd.testing.assert_frame_equal(_sorted(by_step), back)
        for col in T.X_COLUMNS + T.Y_COLUMNS:
            assert err.get(col, 0.0) < POSITION_TOLERANCE_M, (col, err)
        assert err["time"] == 0.0
        for col in ("heading", "speed", "accel", "curvature", "jerk", "length", "width"):
            assert err[col] <= 1e-6 * max(1.0, float(np.nanmax(np.abs(tr[col])))), (col, err)
        perr = _assert_close(pl.sort_values(["step", "which", "k"], kind="stable").reset_index(drop=True),
                             T.read_plans(f"{stem}.plans.parquet"))
        assert perr["x"] < POSITION_TOLERANCE_M and perr["y"] < POSITION_TOLERANCE_M
        # the point of the format: well under half the float64 zstd file
        assert Path(f"{stem}.trace.parquet").stat().st_size < 0.5 * Path(f"{stem}.f64.parquet").stat().st_size


def _log_from_trace(log, trace: pd.DataFrame):
    """``log`` with its ego states and agent boxes replaced by those read from a stored trace."""
    from sncosim.types import AgentTable

    ego = trace[trace["kind"] == "ego"].sort_values("step")
    ag = trace[trace["kind"] != "ego"]
    states = ego[["rear_x", "rear_y", "heading", "speed", "accel", "curvature", "jerk"]].to_numpy(float)
    agents = AgentTable(step=ag["step"].to_numpy(int), id=ag["id"].to_numpy(object), kind=ag["kind"].to_numpy(object),
                        x=ag["x"].to_numpy(float), y=ag["y"].to_numpy(float), theta=ag["heading"].to_numpy(float),
                        length=ag["length"].to_numpy(float), width=ag["width"].to_numpy(float),
                        v=ag["speed"].to_numpy(float))
    assert np.array_equal(ego["time"].to_numpy(), log.times)
    return replace(log, ego=states, agents=agents)


def test_events_from_the_stored_trace_equal_the_events_from_memory(real_cells):
    from sncosim.runner.cell import score

    fired = 0
    for ep, _, _, stem in real_cells:
        want = score(ep, None)
        stored = replace(ep, log=_log_from_trace(ep.log, T.read_trace(f"{stem}.trace.parquet")))
        got = score(stored, None)
        for e in EVENTS:
            assert got[e] == want[e], (stem.name, e, want[e + "_detail"], got[e + "_detail"])
            assert got[e + "_time"] == want[e + "_time"] or (np.isnan(got[e + "_time"]) and np.isnan(want[e + "_time"]))
        fired += sum(bool(want[e]) for e in EVENTS)
    assert fired >= 1  # the cells were chosen for their events: the comparison is not vacuous
