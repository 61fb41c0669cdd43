"""Benchmark: MLPlanner.plan() per step on one core, on real observations from a SUMO scene.

    python bench/ml_plan.py [--checkpoint models/ml_planner.pt] [--scenario scenarios/grid.toml] [--n 300]
                            [--baseline GIT_REV] [--rounds 3]

Prints the median / p95 / max wall time of one plan (features + network + rollout) of the numpy
network path (the planner's default) and of the torch network path (``MLPlanner(fast=False)``), and
for reference build_observation (the lead's observation step, not part of the planner budget).

``--baseline REV`` also times the planner of git revision REV (its ``sncosim`` package exported to a
temporary folder) on the same observations: each round runs REV and the working tree in fresh
processes one after the other, so both see the same machine load; the medians are over all rounds.
Targets: <= 3 ms median per plan on one core (issue #11); 2x cheaper, <= 0.9 ms (issue #14).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _summary(label: str, ms: list[float]) -> str:
    ms = sorted(ms)
    return (
        f"{label}: median {statistics.median(ms):.3f} ms, p95 {ms[int(0.95 * len(ms)) - 1]:.3f} ms, "
        f"max {ms[-1]:.2f} ms over {len(ms)} plans"
    )


def _time_plans(observations, checkpoint: str, n: int, **planner_kw) -> list[float]:
    """Wall time (ms) of ``n`` plans cycling over the observations, after a 5-plan warm-up."""
    import torch

    from sncosim.planners.ml import MLPlanner

    torch.set_num_threads(1)
    planner = MLPlanner(checkpoint, **planner_kw)
    for o in observations[:5]:
        planner.plan(o)
    times = []
    for i in range(n):
        o = observations[i % len(observations)]
        t0 = time.perf_counter()
        planner.plan(o)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def _worker(obs_file: str, checkpoint: str, n: int) -> None:
    """Subprocess entry (``--worker``): time the importable sncosim's planner, print JSON ms."""
    with open(obs_file, "rb") as fh:
        observations = pickle.load(fh)
    print(json.dumps(_time_plans(observations, checkpoint, n)))


def _observations(scenario: str):
    from sncosim.ml.record import RecordJob, frames_from_table, record_scene
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.observe import build_observation
    from sncosim.types import VehicleParams

    _, table, meta = record_scene(RecordJob(scenario, 1, 3.0))
    frames = frames_from_table(table)
    roadmap = load_roadmap(meta["network"])
    last = frames[-1]
    vp = VehicleParams()
    observations, t_obs = [], []
    for vid, kind in zip(last.ids, last.kinds):
        if kind == "car" and vid in meta["routes"]:
            try:
                route = roadmap.route(tuple(meta["routes"][vid]))
            except ValueError:
                continue
            t0 = time.perf_counter()
            observations.append(build_observation(frames[-11:], roadmap, vid, route, vp))
            t_obs.append(time.perf_counter() - t0)
    return observations, t_obs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", default=str(ROOT / "models" / "ml_planner.pt"))
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "grid.toml"))
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--baseline", help="git revision whose planner is timed side by side")
    ap.add_argument("--rounds", type=int, default=3, help="baseline / working-tree process pairs")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    checkpoint = str(Path(args.checkpoint).resolve())
    if args.worker:
        _worker(args.worker, checkpoint, args.n)
        return

    observations, t_obs = _observations(args.scenario)
    print(
        f"observations: {len(observations)} cars of {Path(args.scenario).stem}; agents/obs "
        f"{statistics.mean(len(o.agents) for o in observations):.1f}, lanes/obs "
        f"{statistics.mean(len(o.lanes) for o in observations):.1f}"
    )
    if args.baseline:
        with tempfile.TemporaryDirectory(prefix="ml_plan_bench_") as tmp:
            from revision import export_sncosim  # bench/revision.py (this script's folder; ROOT stays off the path)

            base_src = export_sncosim(args.baseline, Path(tmp))
            obs_file = Path(tmp) / "observations.pkl"
            obs_file.write_bytes(pickle.dumps(observations))
            runs: dict[str, list[float]] = {args.baseline: [], "working tree": []}
            for _ in range(args.rounds):
                for label, src in ((args.baseline, base_src), ("working tree", ROOT)):
                    env = {**os.environ, "PYTHONPATH": str(src)}
                    cmd = [sys.executable, __file__, "--worker", str(obs_file), "--n", str(args.n)]
                    out = subprocess.run(cmd + ["--checkpoint", checkpoint], env=env, check=True, capture_output=True)
                    runs[label] += json.loads(out.stdout.decode().strip().splitlines()[-1])
            for label, ms in runs.items():
                print(_summary(f"plan, {label} (1 thread, {args.rounds} processes)", ms))
            ratio = statistics.median(runs[args.baseline]) / statistics.median(runs["working tree"])
            print(f"speed-up of the median: {ratio:.2f}x")
    print(_summary("plan, numpy network (1 thread)", _time_plans(observations, checkpoint, args.n)))
    print(_summary("plan, torch network (1 thread)", _time_plans(observations, checkpoint, args.n, fast=False)))
    print(f"build_observation (reference): median {statistics.median(t_obs) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
