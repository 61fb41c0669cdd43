"""Benchmark: MLPlanner.plan() per step on one core, on real observations from a SUMO scene.

    python bench/ml_plan.py [--checkpoint models/ml_planner.pt] [--scenario scenarios/grid.toml] [--n 300]

Prints the median / p95 / max wall time of one plan (features + network + rollout) and, for
reference, of build_observation (the lead's observation step, not part of the planner budget).
Target: <= 3 ms median per plan on one core (issue #11).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", default=str(ROOT / "models" / "ml_planner.pt"))
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "grid.toml"))
    ap.add_argument("--n", type=int, default=300)
    args = ap.parse_args()
    torch.set_num_threads(1)

    from sncosim.ml.record import RecordJob, frames_from_table, record_scene
    from sncosim.planners.ml import MLPlanner
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.observe import build_observation
    from sncosim.types import VehicleParams

    _, table, meta = record_scene(RecordJob(args.scenario, 1, 3.0))
    frames = frames_from_table(table)
    roadmap = load_roadmap(meta["network"])
    last = frames[-1]
    obs_list = []
    for vid, kind in zip(last.ids, last.kinds):
        if kind == "car" and vid in meta["routes"]:
            try:
                route = roadmap.route(tuple(meta["routes"][vid]))
            except ValueError:
                continue
            obs_list.append((frames[-11:], vid, route))
    vp = VehicleParams()
    t_obs = []
    observations = []
    for fr, vid, route in obs_list:
        t0 = time.perf_counter()
        observations.append(build_observation(fr, roadmap, vid, route, vp))
        t_obs.append(time.perf_counter() - t0)
    planner = MLPlanner(args.checkpoint)
    for o in observations[:5]:  # warm-up
        planner.plan(o)
    times = []
    for i in range(args.n):
        o = observations[i % len(observations)]
        t0 = time.perf_counter()
        planner.plan(o)
        times.append(time.perf_counter() - t0)
    times.sort()
    ms = [t * 1e3 for t in times]
    print(f"observations: {len(observations)} cars of {Path(args.scenario).stem}; agents/obs "
          f"{statistics.mean(len(o.agents) for o in observations):.1f}, lanes/obs "
          f"{statistics.mean(len(o.lanes) for o in observations):.1f}")
    print(f"plan (1 thread): median {statistics.median(ms):.2f} ms, p95 {ms[int(0.95 * len(ms)) - 1]:.2f} ms, "
          f"max {ms[-1]:.2f} ms over {len(ms)} plans")
    print(f"build_observation (reference): median {statistics.median(t_obs) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
