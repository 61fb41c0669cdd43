"""`sncosim report` time against the number of cells, on synthesised results folders.

    python bench/report.py [--cells 300 1000 3000] [--steps 300] [--agents 25] [--event-share 0.15] [--out DIR]

Each folder has N cells (4 planners x N/4 scenes over 3 scenarios) with the full results schema,
a realistic trace (``--steps`` ego steps, 30 s, with ``--agents`` agents each), written as the
runner writes it (sncosim.tracefile), and plans per cell, and a small
road map per scenario, laid out as a matrix run lays them out (docs/results.md). A cell has each
of the five events with a fixed probability (``--event-share`` of the cells have at least one;
deterministic, numpy seed 0). Then `sncosim report DIR` runs in this process (Table I to a null
stream; the modules are imported beforehand, so interpreter start-up is not counted), timed with
time.perf_counter. The table prints seconds, seconds per 1,000 cells, scene pages written and the
size of report.html side by side, and the ratio of seconds per cell between the largest and the
smallest N (1.0 = linear; below 1 where fixed costs dominate the small N). Target (issue #14):
3,000 cells <= 60 s. The time to synthesise a folder is not counted.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.files import atomic_write_parquet
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.runner.store import ResultStore, normalize
from sncosim.tracefile import write_plans, write_trace

PLANNERS = ("ml", "ml+fallback", "idm", "expert")
SCENARIOS = ("intersection", "grid", "arterial")
CAUSES = ("collision_agent", "red_light", "kinematics", "road_boundary")
CELL_MILES = 0.06  # mi per cell, about a 10 s scene at 10 m/s
VARIANTS = 8  # distinct synthetic traces per kind of planner


def synth_map() -> dict:
    """A 3 x 3 grid of two-way 200 m roads with 3.2 m lanes and a crosswalk per junction (SUMO x/y m)."""
    lanes, crosswalks, junctions = [], [], []
    for i in range(3):
        c = 200.0 * i
        for sign in (1, -1):
            lanes.append({"id": f"h{i}{sign}", "w": 3.2, "car": True, "internal": False,
                          "pts": [[-100.0, c + 1.6 * sign], [500.0, c + 1.6 * sign]]})
            lanes.append({"id": f"v{i}{sign}", "w": 3.2, "car": True, "internal": False,
                          "pts": [[c + 1.6 * sign, -100.0], [c + 1.6 * sign, 500.0]]})
        for j in range(3):
            x, y = 200.0 * j, c
            junctions.append({"pts": [[x - 5, y - 5], [x + 5, y - 5], [x + 5, y + 5], [x - 5, y + 5]]})
            crosswalks.append({"pts": [[x - 5, y + 6], [x + 5, y + 6], [x + 5, y + 8], [x - 5, y + 8]]})
    return {"lanes": lanes, "crosswalks": crosswalks, "junctions": junctions}


def synth_trace(rng: np.random.Generator, steps: int, agents: int, with_fallback: bool) -> pd.DataFrame:
    """A straight drive along y = 1.6 m with ``agents`` cars ahead (trace schema of docs/results.md)."""
    t = np.arange(steps) * 0.1
    speed = 10.0 + rng.normal(0.0, 0.3, steps)
    x = np.cumsum(speed) * 0.1
    decision = np.where(rng.random(steps) < 0.2, "fallback", "feasible") if with_fallback else np.full(steps, "")
    ego = pd.DataFrame({"step": np.arange(steps), "time": 100.0 + t, "id": "ego", "kind": "ego", "x": x, "y": 1.6,
                        "heading": 0.0, "speed": speed, "accel": np.gradient(speed, 0.1), "length": 4.6,
                        "width": 1.9, "rear_x": x - 1.5, "rear_y": 1.6, "curvature": 0.0, "jerk": 0.0,
                        "decision": decision, "failed_checks": np.where(decision == "fallback", "red_light", ""),
                        "candidate": ""})
    rows = [ego]
    for a in range(agents):
        rows.append(pd.DataFrame({"step": np.arange(steps), "time": 100.0 + t, "id": f"veh{a}", "kind": "car",
                                  "x": x + 15.0 * (a + 1), "y": 1.6 - 3.2 * (a % 2), "heading": 0.0,
                                  "speed": speed, "length": 4.5, "width": 1.8}))
    return pd.concat(rows, ignore_index=True)


def synth_plans(x: np.ndarray, steps: int) -> pd.DataFrame:
    rows = []
    for s in range(0, steps, 5):
        for which in ("executed", "proposal"):
            k = np.arange(10)
            rows.append(pd.DataFrame({"step": s, "which": which, "k": k, "x": x[s] + 2.0 * k,
                                      "y": 1.6 + (0.1 * k if which == "proposal" else 0.0)}))
    return pd.concat(rows, ignore_index=True)


def synthesise(root: Path, cells: int, steps: int, agents: int, event_share: float) -> pd.DataFrame:
    """A results folder of ``cells`` cells under ``root`` (see the module doc); returns results."""
    rng = np.random.default_rng(0)
    p_event = 1.0 - (1.0 - event_share) ** (1.0 / len(EVENT_NAMES))  # per event, independent
    store = ResultStore(root)
    root.mkdir(parents=True, exist_ok=True)
    mp = synth_map()
    (root / "maps").mkdir(exist_ok=True)
    for sc in SCENARIOS:
        (root / "maps" / f"{sc}.json").write_text(json.dumps(mp))
    scenes = math.ceil(cells / len(PLANNERS))
    # a few distinct tiny traces and plans, copied to each cell's paths (writing 2 x N Parquet files
    # from pandas would dominate the set-up; the report reads each file it needs all the same)
    variants = {}
    for fb in (False, True):
        for v in range(VARIANTS):
            tr = synth_trace(rng, steps, agents, fb)
            tpath, ppath = root / "variants" / f"t{int(fb)}{v}.parquet", root / "variants" / f"p{int(fb)}{v}.parquet"
            write_trace(tr, tpath)
            write_plans(synth_plans(tr[tr["kind"] == "ego"]["x"].to_numpy(), steps), ppath)
            variants[fb, v] = (tpath, ppath, float((tr["decision"] == "fallback").mean()))
    rows = []
    for i in range(scenes):
        sc, idx = SCENARIOS[i % len(SCENARIOS)], i // len(SCENARIOS)
        for planner in PLANNERS:
            if len(rows) == cells:
                break
            fb = planner.endswith("+fallback")
            trace_rel = f"traces/{sc}/{idx:03d}__{planner}.parquet"
            plans_rel = f"plans/{sc}/{idx:03d}__{planner}.parquet"
            tpath, ppath, fb_share = variants[fb, len(rows) % VARIANTS]
            for src, rel in ((tpath, trace_rel), (ppath, plans_rel)):
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, root / rel)
            ev = {e: bool(rng.random() < p_event) for e in EVENT_NAMES}
            rows.append({
                "scenario": sc, "scene": idx, "scene_id": f"{sc}/{idx:03d}", "planner": planner, "model": "",
                "seed": 1 + idx % 4, "status": "ok", "error": "", "miles": CELL_MILES * (0.8 + 0.4 * rng.random()),
                "duration_s": steps * 0.1, **ev,
                **{f"{e}_time": (100.0 + steps * 0.05) if ev[e] else math.nan for e in EVENT_NAMES},
                **{f"{e}_detail": "synthetic" if ev[e] else "" for e in EVENT_NAMES},
                "fallback_fraction": fb_share if fb else math.nan,
                **{f"cause_{c}": int(rng.integers(0, 5)) if fb else 0 for c in CAUSES},
                "route_completion": 0.9, "end_reason": "duration", "sumo_collision": False, "wall_s": 1.0,
                "trace": trace_rel, "plans": plans_rel, "cell": f"{len(rows):016x}", "run_scene": idx,
                "cell_wall_s": 1.5, "worker_pid": 1, "peak_rss_mb": 300.0,
            })
    df = normalize(pd.DataFrame(rows)).sort_values(["scenario", "scene", "planner", "model", "seed"], kind="stable")
    atomic_write_parquet(df.reset_index(drop=True), root / "results.parquet")
    store.write_manifest({"format": "sncosim-results", "version": 1, "cells": len(df), "status": "complete",
                          "matrix": {"name": f"bench-{cells}", "file": "bench.matrix.toml",
                                     "scenario_files": {s: f"scenarios/{s}.toml" for s in SCENARIOS}}})
    return df


def time_report(root: Path) -> tuple[float, float]:
    """Wall and CPU seconds (time.process_time: the machine may be shared) of `sncosim report root`."""
    from sncosim.cli import main

    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(["report", str(root)])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if rc != 0:
        raise SystemExit(f"sncosim report {root} exited {rc}")
    return wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, nargs="+", default=[300, 1000, 3000])
    ap.add_argument("--steps", type=int, default=300, help="ego steps per trace")
    ap.add_argument("--agents", type=int, default=25, help="agents per step")
    ap.add_argument("--event-share", type=float, default=0.15, help="share of cells with at least one event")
    ap.add_argument("--out", default=None, help="folder for the synthesised results (default: a temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the synthesised folders")
    args = ap.parse_args()
    base = Path(args.out or tempfile.mkdtemp(prefix="sncosim-bench-report-"))
    import sncosim.cli  # noqa: F401  (imports outside the timing: they are start-up, the same for any N)
    import sncosim.report.html  # noqa: F401
    res = []
    for n in args.cells:
        root = base / f"cells{n}"
        if root.exists():
            shutil.rmtree(root)
        t0 = time.perf_counter()
        df = synthesise(root, n, args.steps, args.agents, args.event_share)
        synth_s = time.perf_counter() - t0
        wall, cpu = time_report(root)
        pages = len(list((root / "report" / "scenes").glob("*.html")))
        with_event = int(df[list(EVENT_NAMES)].fillna(False).astype(bool).any(axis=1).sum())
        size = (root / "report.html").stat().st_size / 1e6
        res.append((n, wall, cpu, pages, with_event, size))
        print(f"synthesised {n} cells in {synth_s:.1f} s ({with_event} with an event) -> {root}", flush=True)
        if not args.keep:
            shutil.rmtree(root)
    print(f"\n{'cells':>7}{'report s':>10}{'CPU s':>8}{'CPU s / 1k cells':>18}{'pages':>8}{'with event':>12}"
          f"{'report.html MB':>16}")
    for n, wall, cpu, pages, with_event, size in res:
        print(f"{n:>7}{wall:>10.2f}{cpu:>8.2f}{1000 * cpu / n:>18.2f}{pages:>8}{with_event:>12}{size:>16.2f}")
    if len(res) > 1:
        small, large = min(res), max(res)
        print(f"per-cell CPU time ratio ({large[0]} vs {small[0]} cells): "
              f"{(large[2] / large[0]) / (small[2] / small[0]):.2f} (1.0 = linear)")
    if not args.keep and not args.out:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
