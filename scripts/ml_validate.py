"""Closed-loop validation of ML checkpoints: the matrix that picks and judges the shipped model.

    PYTHONPATH=. python scripts/ml_validate.py --out /tmp/val SCENARIO.toml ... --model A.pt --model B.pt \
        [--seeds 301,302] [--workers 2]

runs ``ml`` alone with every checkpoint plus ``expert`` (the reference for route completion and
passiveness) on the scenes of the given scenario files, through the ordinary matrix runner, and
prints per checkpoint: scenes, scenes with an at-fault collision (with a Wilson 95 % interval), with
a kerb collision, passive scenes, mean route completion of ``ml`` over that of the expert on the
same scenes, and the p95 of the |lateral offset| from the nearest car-lane centre line of the
route's edges on straight parts of the route (:func:`sncosim.ml.drift.offsets`), over every step of
every scene.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

from sncosim.geometry import project_to_polyline
from sncosim.ml.drift import offsets


@dataclass(frozen=True)
class Rate:
    """``k`` of ``n`` scenes, with the Wilson 95 % interval of the share."""

    k: int
    n: int
    low: float
    high: float

    @staticmethod
    def of(k: int, n: int) -> Rate:
        if n == 0:
            return Rate(0, 0, math.nan, math.nan)
        ci = binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
        return Rate(int(k), int(n), float(ci.low), float(ci.high))

    def text(self) -> str:
        return f"{self.k}/{self.n} ({100 * self.k / max(self.n, 1):.1f} %, {100 * self.low:.0f}-{100 * self.high:.0f})"


def _straight_offsets(out: Path, rows, scenes: dict) -> np.ndarray:
    """|lateral offset| (m) on straight route parts, every step of every scene of ``rows``
    (``scenes``: :func:`scenes_of` the matrix)."""
    from sncosim.sumo.network import load_roadmap
    from sncosim.tracefile import read_trace

    vals = []
    for _, r in rows.iterrows():
        if not isinstance(r.get("trace"), str) or not r["trace"]:
            continue
        sc = scenes.get(str(r["scenario"]), {}).get(int(r["scene"]))
        if sc is None:
            continue
        tr = read_trace(out / r["trace"], columns=["kind", "rear_x", "rear_y", "heading"])  # absolute positions
        ego = tr[tr["kind"] == "ego"][["rear_x", "rear_y", "heading"]].to_numpy(float)
        rm = load_roadmap(str(sc.network))
        line = rm.route(sc.ego_route).centerline
        _, _, straight = offsets(ego, line)
        vals.append(nearest_lane_offset(ego[straight, :2], _car_lanes(rm, sc.ego_route)))
    return np.concatenate(vals) if vals else np.zeros(0)


def _car_lanes(rm, edges) -> list[np.ndarray]:
    return [np.asarray(rm.lanes[lid].centerline, dtype=float) for e in edges for lid in rm.edge_lanes.get(e, ())
            if rm.lanes[lid].allows_car and len(rm.lanes[lid].centerline) >= 2]


def nearest_lane_offset(xy: np.ndarray, lanes: list[np.ndarray]) -> np.ndarray:
    """|offset| (m) of each point (M, 2) from the nearest of the centre lines ``lanes`` (the car
    lanes of the route's edges: an ego keeping a lane other than the one the route line follows
    is not off its lane)."""
    if not len(xy) or not lanes:
        return np.zeros(0)
    return np.min([np.abs(project_to_polyline(xy, ln)[1]) for ln in lanes], axis=0)


def summarise(out: Path, results, scenes: dict, expert_results=None) -> dict:
    """Per model (checkpoint path, '' = shipped) the figures of the module docstring; the expert's
    rows come from ``expert_results`` when given (the same scenes run in another folder)."""
    ok = results[results["status"] == "ok"]
    ex = ok if expert_results is None else expert_results[expert_results["status"] == "ok"]
    expert = ex[ex["planner"] == "expert"].set_index(["scenario", "scene"])["route_completion"]
    summary = {}
    for model, g in ok[ok["planner"] == "ml"].groupby("model"):
        n = len(g)
        keys = list(zip(g["scenario"], g["scene"]))
        ref = np.array([expert.get(k, np.nan) for k in keys], dtype=float)
        rc = g["route_completion"].to_numpy(float)
        m = np.isfinite(ref)
        offs = _straight_offsets(out, g, scenes)
        summary[model or "(default)"] = {
            "scenes": n,
            "at_fault_collision": Rate.of(int(g["collision_at_fault"].sum()), n).text(),
            "collision_any": Rate.of(int(g["collision"].sum()), n).text(),
            "kerb_collision": Rate.of(int(g["collision_kerb"].sum()), n).text(),
            "passive": Rate.of(int(g["passiveness"].sum()), n).text(),
            "route_completion_vs_expert": float(rc[m].mean() / max(ref[m].mean(), 1e-9)) if m.any() else math.nan,
            "lateral_offset_p95_straight_m": float(np.percentile(offs, 95)) if len(offs) else math.nan,
            "straight_steps": int(len(offs)),
            "miles": float(g["miles"].sum()),
        }
    return summary


def scenes_of(spec) -> dict:
    """Scenario name -> {scene index: Scene} of a matrix, its overrides (seeds) applied."""
    from sncosim.runner.spec import scenario_specs
    from sncosim.scenario import expand_scenes

    return {sc.name: {s.index: s for s in expand_scenes(sc)} for sc in scenario_specs(spec)}


def main(argv: list[str] | None = None) -> int:
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import parse_matrix

    ap = argparse.ArgumentParser(prog="scripts/ml_validate.py", description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--model", action="append", default=[], help="checkpoint (repeat; default: the shipped one)")
    ap.add_argument("--seeds", default="", help="comma-separated seeds overriding the scenarios' own")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--expert-from", default="", help="take the expert's rows from this earlier run's folder "
                    "(same scenes) instead of running it again")
    args = ap.parse_args(argv)
    raw = {
        "name": "ml-validate",
        "description": "ml alone per checkpoint, and the expert",
        "scenarios": [str(Path(s).resolve()) for s in args.scenarios],
        "planners": ["ml"] if args.expert_from else ["ml", "expert"],
        "models": [str(Path(m).resolve()) for m in args.model] or [""],
        "timeout_s": 600.0,
    }
    if args.seeds:
        raw["seeds"] = [int(s) for s in args.seeds.split(",")]
    spec = parse_matrix(raw, "", Path("/"))
    if args.expert_from and (Path(args.expert_from) / "reference").is_dir():
        import shutil

        # the expert's logged egos (passiveness and displacement read them) instead of re-running it
        shutil.copytree(Path(args.expert_from) / "reference", Path(args.out) / "reference", dirs_exist_ok=True)
    run = run_matrix(spec, args.out, workers=args.workers, resume=True, report=False, progress=False)
    res = run.results
    expert = None
    if args.expert_from:
        import pandas as pd

        cells = sorted((Path(args.expert_from) / "cells").glob("*.parquet"))  # finished cells, also mid-run
        expert = pd.concat([pd.read_parquet(c) for c in cells], ignore_index=True)
    print(json.dumps(summarise(Path(args.out), res, scenes_of(spec), expert), indent=1))
    bad = res[res["status"] != "ok"]
    if len(bad):
        print(f"{len(bad)} cells failed; first: {bad.iloc[0]['error']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
