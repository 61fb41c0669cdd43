"""bench/audit_events.py: the independent recomputation of every event (issue 9), on a real tiny run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import shapely

from bench import audit_events as A

pytest.importorskip("libsumo")

REPO = Path(__file__).resolve().parent.parent


def test_audit_agrees_with_a_real_run_and_catches_a_flipped_event(tmp_path):
    matrix = tmp_path / "m.matrix.toml"
    matrix.write_text(
        'name = "audit"\n'
        f'scenarios = ["{REPO / "scenarios" / "intersection.toml"}"]\n'
        'planners = ["idm", "expert"]\nseeds = [1]\nscenes = [0]\nduration_s = 8.0\n'
    )
    out = tmp_path / "run"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sncosim.cli",
            "matrix",
            str(matrix),
            "--out",
            str(out),
            "--executor",
            "sequential",
            "--no-report",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    res = A.audit(out, REPO, show=0)["summary"]
    assert res["rows"] == 2
    assert res["share"] == 1.0, res

    # flip two events of one row: the audit must name exactly those
    df = pd.read_parquet(out / "results.parquet")
    i = df.index[df.planner == "idm"][0]
    for e in ("discomfort_braking", "off_route"):
        df.loc[i, e] = not bool(df.loc[i, e])
    df.to_parquet(out / "results.parquet")
    res = A.audit(out, REPO, show=0)["summary"]
    assert res["share"] == 0.5
    assert {e for e, v in res["events"].items() if v["disagree"]} == {"discomfort_braking", "off_route"}


def test_road_surface_has_no_seam_between_adjacent_lanes_but_a_kerb_outside():
    """grid/006's expert changes lanes on left0A0 at t = 63.1 s: inside the road, > 5 cm from the
    kerb (a float union of the two lane rectangles leaves a zero-width hole on their shared edge)."""
    surface, eroded = A.road_surface(str(REPO / "networks" / "grid" / "grid.net.xml"))
    h = 0.071627
    u = np.array([[np.cos(h), np.sin(h)]])
    straddling = shapely.polygons(A._box_corners(np.array([[44.204757, 147.578241]]), u, 4.8, 1.9))[0]
    assert eroded.contains(straddling)
    # the same box 1.4 m to the right: its right side is past the outer lane edge (y = 143.6)
    outside = shapely.polygons(A._box_corners(np.array([[44.2, 144.0]]), u, 4.8, 1.9))[0]
    assert not eroded.contains(outside) and not surface.contains(outside)
