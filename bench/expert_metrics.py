"""The expert (SUMO drives the ego) on every scene of the given scenarios: its collisions of every
kind, off-route, close calls (SSM-consistent TTC / headway) and its kerb excursions.

    PYTHONPATH=. python -m bench.expert_metrics scenarios/*.toml [--workers 2] [--out FILE.csv]

Per scene: the deepest penetration of the expert's footprint past the bare union of lanes and
junction shapes (``RoadMap.drivable_area``, what SUMO's drivers overrun) and its smallest
clearance to the metrics' road surface (``RoadMap.road_surface``: the kerb the collision rule
uses), then the events. Prints per scenario and in total: scenes, miles, event counts, and the
close-call rate per 1,000 miles with its exact Poisson interval.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys

import numpy as np
import pandas as pd


def one(scene) -> dict:
    from sncosim.metrics.distance import miles
    from sncosim.metrics.footprints import ego_footprints, penetration_depth, road_boundary_clearance
    from sncosim.metrics.registry import score_events
    from sncosim.runner.episode import run_expert
    from sncosim.sumo.network import load_roadmap

    ep = run_expert(scene)
    log = ep.log
    rm = load_roadmap(str(scene.network))
    naive = penetration_depth(ego_footprints(log), rm.drivable_area)
    clear = road_boundary_clearance(log)
    ev = score_events(log)
    return {
        "scenario": scene.scenario, "scene": scene.index, "seed": scene.seed, "miles": miles(log),
        "naive_excursion_m": float(naive.max()) if len(naive) else 0.0,
        "min_kerb_clearance_m": float(clear.min()) if clear is not None and len(clear) else np.nan,
        **{k: bool(r.fired) for k, r in ev.items()},
        "min_ttc_s": ev["close_call"].value, "close_call_detail": ev["close_call"].detail,
    }


def main(argv=None) -> int:
    from sncosim.metrics.rates import poisson_interval
    from sncosim.scenario import load_scenes

    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="+")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="")
    a = ap.parse_args(argv)
    scenes = [s for p in a.scenario for s in load_scenes(p)]
    with mp.get_context("spawn").Pool(a.workers) as pool:
        rows = pool.map(one, scenes, chunksize=1)
    df = pd.DataFrame(rows)
    if a.out:
        df.to_csv(a.out, index=False)
    events = ["collision", "collision_agent", "collision_static", "collision_kerb", "collision_at_fault",
              "close_call", "off_route"]
    g = df.groupby("scenario").agg(scenes=("scene", "size"), miles=("miles", "sum"),
                                   naive_excursion_m=("naive_excursion_m", "max"),
                                   min_kerb_clearance_m=("min_kerb_clearance_m", "min"),
                                   **{e: (e, "sum") for e in events})
    g.loc["total"] = [len(df), df.miles.sum(), df.naive_excursion_m.max(), df.min_kerb_clearance_m.min(),
                      *(int(df[e].sum()) for e in events)]
    pd.set_option("display.width", 250)
    print(g.to_string(float_format=lambda x: f"{x:.3f}"))
    k, m = int(df.close_call.sum()), float(df.miles.sum())
    lo, hi = poisson_interval(k)
    print(f"expert close calls: {k} in {m:.2f} miles = {1000 * k / m:.1f} per 1,000 miles "
          f"[95% exact Poisson {1000 * lo / m:.1f}, {1000 * hi / m:.1f}]")
    for _, r in df[df.close_call].iterrows():
        print(f"  {r.scenario}/{r.scene:03d}: {r.close_call_detail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
