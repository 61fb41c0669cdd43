"""The fallback decision on real closed-loop steps: latency per step and bit-identity against a git revision.

    python bench/fallback_replay.py [--baseline main] [--rounds 3] [--cache DIR] [--scenarios ...]
                                    [--scenes 0 1 2] [--seed 5] [--planners ml+fallback]

First records every ``decide`` input (observation, proposal, stop memory, previous harsh braking) of
the given cells, run closed loop in this process with the working tree's code (cached as a pickle in
``--cache``; delete it to record again). Then each of ``--rounds`` rounds decides on all recorded
steps in a fresh process of the baseline revision (its ``sncosim`` package exported to a temporary
folder) and one of the working tree, one after the other, so both see the same machine load; every
network's context is warmed first (one step in 50), so tile building is not timed. Prints the wall
ms per step of all steps, of the steps whose proposal passes ('feasible') and of those it replaces
('replaced': candidates, screen, selection), p50 / p95 / mean over all rounds, the ratio of the
means, and whether every decision (label, failed checks, candidate family, confirming, executed
states) is the same. Exit status 1 on any difference. Unlike bench/fallback.py's micro-scenes, these
are the steps a matrix pays for: SUMO's agents, real kerbs, 91 % of them proposals that pass (the
default cells). Each step is decided under the config its cell ran with (ablations included).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import pickle  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(len(sys.path) if "--worker" in sys.argv else 0, str(ROOT))  # a worker's sncosim: PYTHONPATH

from bench.revision import export_sncosim  # noqa: E402


def record(scenarios: list[str], scenes: list[int], seed: int, planners: list[str]) -> list[tuple]:
    """(network path, config, observation, proposal, decide keywords) of every step of the cells, in order."""
    import sncosim.planners.fallback as wrapper
    from sncosim.planners.registry import make_planner
    from sncosim.runner.episode import run_episode
    from sncosim.runner.spec import expand_cells, parse_matrix

    raw = {"name": "replay", "scenarios": [str(ROOT / "scenarios" / f"{s}.toml") for s in scenarios],
           "planners": planners, "seeds": [seed], "scenes": scenes}
    steps, network = [], [""]
    decide = wrapper.decide

    def spy(observation, proposal, context, **kw):
        steps.append((network[0], context.config, observation, proposal, kw))
        return decide(observation, proposal, context, **kw)

    wrapper.decide = spy
    try:
        for cell in expand_cells(parse_matrix(raw, "bench", ROOT)):
            network[0] = str(cell.scene.network)
            run_episode(cell.scene, make_planner(cell.planner, cell.model_path or None))
            print(f"  recorded {cell.planner} {cell.scene.scenario}/{cell.scene.index:03d}: {len(steps)} steps",
                  file=sys.stderr, flush=True)
    finally:
        wrapper.decide = decide
    return steps


def worker(step_file: str, out_file: str) -> None:
    """Decide on every recorded step with the importable sncosim; pickle (records, ms per step)."""
    from sncosim.fallback import FallbackContext, decide
    from sncosim.sumo.network import load_roadmap

    steps = pickle.loads(Path(step_file).read_bytes())
    contexts = {}
    for net, config, *_ in steps:
        if (net, config) not in contexts:
            contexts[net, config] = FallbackContext.build(load_roadmap(net), config)
    for net, config, obs, prop, kw in steps[:: max(1, len(steps) // 50)]:  # build the tiles the steps read
        decide(obs, prop, contexts[net, config], **kw)
    records, ms = [], []
    for net, config, obs, prop, kw in steps:
        t0 = time.perf_counter()
        d = decide(obs, prop, contexts[net, config], **kw)
        ms.append((time.perf_counter() - t0) * 1e3)
        records.append((d.label, d.failed_checks, d.candidate_family, d.confirming, d.executed.states))
    Path(out_file).write_bytes(pickle.dumps((records, ms)))


def summary(ms: np.ndarray, feasible: np.ndarray) -> str:
    """p50 / p95 / mean (ms) of all steps, the feasible ones and the replaced ones."""
    parts = []
    for name, sel in (("all", np.ones(len(ms), bool)), ("feasible", feasible), ("replaced", ~feasible)):
        x = ms[sel]
        parts.append(f"{name} (n={len(x)}) p50 {np.median(x):.2f} p95 {np.percentile(x, 95):.2f} mean {x.mean():.2f}"
                     if len(x) else f"{name} (n=0)")
    return " | ".join(parts)


def same(a: tuple, b: tuple) -> bool:
    return a[:4] == b[:4] and a[4].dtype == b[4].dtype and np.array_equal(a[4], b[4], equal_nan=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main", help="git revision to time and compare with (default main)")
    ap.add_argument("--rounds", type=int, default=3, help="baseline / working-tree process pairs")
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "sncosim-fallback-replay"))
    ap.add_argument("--scenarios", nargs="+", default=["intersection", "grid", "arterial", "stress/arterial"])
    ap.add_argument("--scenes", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--planners", nargs="+", default=["ml+fallback"])
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    key = "_".join([*(s.replace("/", "-") for s in args.scenarios), *map(str, args.scenes), str(args.seed),
                    *args.planners])
    step_file = Path(args.cache) / f"steps2_{key}.pkl"  # steps2: with each step's config
    if not step_file.is_file():
        step_file.parent.mkdir(parents=True, exist_ok=True)
        steps = record(args.scenarios, args.scenes, args.seed, args.planners)
        step_file.write_bytes(pickle.dumps(steps))
    n_steps = len(pickle.loads(step_file.read_bytes()))
    got: dict[str, tuple[list, list]] = {args.baseline: ([], []), "working tree": ([], [])}
    with tempfile.TemporaryDirectory(prefix="fallback_replay_") as tmp:
        base_src = export_sncosim(args.baseline, Path(tmp))
        for _ in range(args.rounds):
            for label, src in ((args.baseline, base_src), ("working tree", ROOT)):
                out = Path(tmp) / "out.pkl"
                env = {**os.environ, "PYTHONPATH": str(src)}
                subprocess.run([sys.executable, __file__, "--worker", str(step_file), str(out)], env=env, check=True)
                records, ms = pickle.loads(out.read_bytes())
                got[label][0].append(records)
                got[label][1].extend(ms)
    base_records, ours_records = got[args.baseline][0][0], got["working tree"][0][0]
    feasible = np.array([r[0] == "feasible" for r in ours_records] * args.rounds)
    print(f"{n_steps} recorded steps ({', '.join(args.planners)}; {', '.join(args.scenarios)}; scenes {args.scenes}, "
          f"seed {args.seed}) x {args.rounds} rounds, ms per decision (wall, one thread):")
    means = {}
    for label, (_, ms) in got.items():
        ms = np.array(ms)
        means[label] = ms.mean()
        print(f"  {label:14s} {summary(ms, feasible)}")
    ratio = means[args.baseline] / means["working tree"]
    print(f"  ratio {args.baseline} / working tree (mean, all steps): {ratio:.2f}x")
    diff = [i for i, (a, b) in enumerate(zip(base_records, ours_records, strict=True)) if not same(a, b)]
    first = f" (first {diff[:10]})" if diff else ""
    print(f"  decisions differing from {args.baseline}: {len(diff)} of {n_steps}{first}")
    sys.exit(1 if diff else 0)


if __name__ == "__main__":
    main()
