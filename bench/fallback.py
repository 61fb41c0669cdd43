"""Fallback decision latency on one core: p50 / p99 (ms) with >= 30 agents, >= 50 candidates, 4 s at 0.1 s.

Run: ``python bench/fallback.py [--n 300] [--predictor ctrv_junction|ctrv|lane]`` (default the shipped
``ctrv_junction``). Threads are pinned to 1
before numpy / torch load. Scenes are micro-scenes (tests/junction_microscenes.py) with 30
agents within 60 m (a leader, queued and parked cars, oncoming and crossing traffic,
pedestrians on a crosswalk) and a red light ahead, so the proposal fails and every candidate is
generated and screened (feasibility, legality), and collision-checked closest first until one is
free; the feasible-proposal path (green light, the proposal is a trajectory the layer accepts) is
timed separately, and so is a blocked lane (the leader stopped 9-13 m ahead: the closest
candidates collide, so many more are collision-checked before one is chosen). Each line gives
wall p50 / p95 / p99 / max and process-CPU p50 / p99 (ms); on a shared machine trust the CPU times.

``--baseline REV`` also times git revision REV's layer (its ``sncosim`` package exported to a
temporary folder) on the same scenes: each of ``--rounds`` rounds runs REV and the working tree in
fresh processes one after the other, so both see the same machine load; the percentiles are over all
rounds, and the ratio is REV's p50 over the working tree's.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
# this checkout's sncosim and the tests' micro-scenes; a --worker takes sncosim from PYTHONPATH (ROOT last)
sys.path.insert(len(sys.path) if "--worker" in sys.argv else 0, str(ROOT))

from bench.revision import export_sncosim  # noqa: E402
from sncosim.fallback import FallbackConfig, FallbackContext, decide  # noqa: E402
from sncosim.fallback.candidates import generate_candidates  # noqa: E402
from sncosim.types import AgentKind, Observation  # noqa: E402
from tests import junction_microscenes as ms  # noqa: E402


def scene(rng: np.random.Generator, red: bool, blocked: bool = False) -> Observation:
    """30 agents around the ego at 10-13 m/s on the micro road; ``blocked``: the leader stands 9-13 m ahead."""
    if blocked:
        ag = [ms.agent("lead", 9.0 + rng.uniform(0, 4), 0.0, v=0.0)]
    else:
        ag = [ms.agent("lead", 35.0 + rng.uniform(0, 10), 0.0, v=8.0 + rng.uniform(0, 2))]
    for i in range(10):  # oncoming lane
        ag.append(ms.agent(f"on{i}", -40.0 + 10.0 * i + rng.uniform(0, 3), ms.LANE_W, theta=np.pi,
                           v=rng.uniform(8, 13), lane_id="w_0"))
    for i in range(6):  # crossing road, both directions
        y = -50.0 + 18.0 * i + rng.uniform(0, 3)
        ag.append(ms.agent(f"cr{i}", ms.JUNCTION_X + 1.6, y, theta=np.pi / 2, v=rng.uniform(0, 10), lane_id="n_0"))
    for i in range(5):  # behind the ego
        ag.append(ms.agent(f"bh{i}", -12.0 - 9.0 * i, 0.0, v=rng.uniform(8, 11)))
    for i in range(4):  # parked on the far side
        ag.append(ms.agent(f"pk{i}", -30.0 + 15.0 * i, ms.LANE_W + 2.6, v=0.0, stopped_for_s=60.0, lane_id="w_0"))
    peds = []
    for i in range(4):
        pid = f"p{i}"
        peds.append(pid)
        ag.append(ms.agent(pid, 52.0 + rng.uniform(0, 2), -3.0 + 2.5 * i, theta=np.pi / 2, v=1.2,
                           kind=AgentKind.PEDESTRIAN, length=0.5, width=0.6, lane_id=":c"))
    obs = ms.observation(v=10.0 + rng.uniform(0, 3), y=rng.uniform(-0.3, 0.3), agents=ag,
                         crosswalks=(ms.crosswalk(50.0, peds=tuple(peds)),))
    return ms.with_stop_line(obs, "r" if red else "G", 48.0)


def timings(n: int, red: bool, config: FallbackConfig, rm, blocked: bool = False
            ) -> tuple[np.ndarray, np.ndarray, list[str], int]:
    """Wall and process-CPU milliseconds per decision, the labels, and the candidate count."""
    rng = np.random.default_rng(0)
    context = FallbackContext.build(rm, config)
    out, cpu, labels = [], [], []
    scenes = [scene(rng, red, blocked) for _ in range(n)]
    decide(scenes[0], ms.constant(scenes[0]), context)  # warm the context's raster tiles
    for obs in scenes:
        prop = ms.constant(obs)
        if not red:  # a proposal that passes: the candidate the layer itself would choose
            prop = decide(obs, prop, context).executed
        t0, c0 = time.perf_counter(), time.process_time()
        d = decide(obs, prop, context)
        out.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        labels.append(d.label)
    n_cand = len(generate_candidates(scenes[0], 40, 0.1)[0].states)
    return np.array(out) * 1e3, np.array(cpu) * 1e3, labels, n_cand


CASES = (("infeasible proposal (red light) -> candidates", True, False),
         ("feasible proposal (green) -> checks only", False, False),
         ("blocked lane (red, leader stopped ahead)", True, True))


def measure(n: int, predictor: str) -> dict[str, dict]:
    """Each case's wall and CPU ms per decision, its label counts and candidate count."""
    rm = ms.roadmap()
    config = FallbackConfig(predictor=predictor)
    out = {}
    for what, red, blocked in CASES:
        wall, cpu, labels, n_cand = timings(n, red, config, rm, blocked)
        out[what] = {"wall": wall.tolist(), "cpu": cpu.tolist(), "n_cand": n_cand,
                     "labels": {k: labels.count(k) for k in sorted(set(labels))}}
    return out


def line(what: str, got: dict, predictor: str, n_agents: int) -> str:
    """One case's line: wall p50 / p95 / p99 / max and CPU p50 / p99 (ms)."""
    wall, cpu = np.array(got["wall"]), np.array(got["cpu"])
    p50, p95, p99 = np.percentile(wall, (50, 95, 99))
    return (f"{what:50s} predictor={predictor} agents={n_agents} candidates={got['n_cand']} horizon=4.0s "
            f"n={len(wall)}: p50 {p50:.2f} ms  p95 {p95:.2f} ms  p99 {p99:.2f} ms  max {wall.max():.2f} ms "
            f"| cpu p50 {np.percentile(cpu, 50):.2f} p99 {np.percentile(cpu, 99):.2f} ms | labels {got['labels']}")


def side_by_side(rev: str, rounds: int, n: int, predictor: str) -> dict[str, dict[str, dict]]:
    """REV's and the working tree's measure() over ``rounds`` alternating pairs of fresh processes."""
    runs: dict[str, dict[str, dict]] = {rev: {}, "working tree": {}}
    with tempfile.TemporaryDirectory(prefix="fallback_bench_") as tmp:
        base_src = export_sncosim(rev, Path(tmp))
        for _ in range(rounds):
            for label, src in ((rev, base_src), ("working tree", ROOT)):
                env = {**os.environ, "PYTHONPATH": str(src)}
                cmd = [sys.executable, __file__, "--worker", "--n", str(n), "--predictor", predictor]
                got = json.loads(subprocess.run(cmd, env=env, check=True, capture_output=True).stdout.decode()
                                 .strip().splitlines()[-1])
                for what, rec in got.items():
                    acc = runs[label].setdefault(what, {"wall": [], "cpu": [], "n_cand": rec["n_cand"], "labels": {}})
                    acc["wall"] += rec["wall"]
                    acc["cpu"] += rec["cpu"]
                    for k, v in rec["labels"].items():
                        acc["labels"][k] = acc["labels"].get(k, 0) + v
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--predictor", default="ctrv_junction", choices=("ctrv_junction", "ctrv", "lane"),
                    help="the layer's predictor (default: the shipped one, FallbackConfig's)")
    ap.add_argument("--baseline", help="git revision whose layer is timed side by side")
    ap.add_argument("--rounds", type=int, default=3, help="baseline / working-tree process pairs")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    if args.worker:
        print(json.dumps(measure(args.n, args.predictor)))
        return
    n_agents = len(scene(np.random.default_rng(0), True).agents)
    if args.baseline:
        runs = side_by_side(args.baseline, args.rounds, args.n, args.predictor)
        for what, _, _ in CASES:
            base, ours = runs[args.baseline][what], runs["working tree"][what]
            print(what)
            for label, got in ((args.baseline, base), ("working tree", ours)):
                tag = f"{label} ({args.rounds} processes)"
                print(f"  {tag:30s} " + line("", got, args.predictor, n_agents).strip())
            print(f"  {'ratio ' + args.baseline + ' / working tree':30s} "
                  f"wall p50 {np.median(base['wall']) / np.median(ours['wall']):.2f}x  "
                  f"cpu p50 {np.median(base['cpu']) / np.median(ours['cpu']):.2f}x  "
                  f"cpu p99 {np.percentile(base['cpu'], 99) / np.percentile(ours['cpu'], 99):.2f}x")
        return
    for what, got in measure(args.n, args.predictor).items():
        print(line(what, got, args.predictor, n_agents))
    ml = ml_plan_ms(args.n)
    if ml is not None:
        print(f"{'ML planner (shipped model) plan() on the same scenes':50s} n={args.n}: "
              f"p50 {np.percentile(ml, 50):.2f} ms  p99 {np.percentile(ml, 99):.2f} ms  max {ml.max():.2f} ms")


def ml_plan_ms(n: int) -> np.ndarray | None:
    """Wall ms of the ML planner's own plan() on the same red-light scenes (None without a model)."""
    from sncosim.planners.base import PlannerInit
    from sncosim.planners.ml import MLPlanner

    ckpt = ROOT / "models" / "ml_planner.pt"
    if not ckpt.is_file():
        return None
    rng = np.random.default_rng(0)
    scenes = [scene(rng, True) for _ in range(n)]
    planner = MLPlanner(str(ckpt))
    planner.initialize(PlannerInit(scenes[0].route, ms.roadmap(), scenes[0].vehicle, 0.1, 0))
    planner.plan(scenes[0])
    out = []
    for obs in scenes:
        t0 = time.perf_counter()
        planner.plan(obs)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


if __name__ == "__main__":
    main()
