"""Throughput of a fixed small matrix: ego-miles per core-hour per planner and where the time goes.

    python bench/throughput.py [--scenarios intersection grid arterial] [--scenes 0 1] [--seeds 1]
                               [--planners ml ml+fallback idm expert] [--out /tmp/sncosim-throughput]

Runs the matrix (the given scenarios x scenes x planners, the scenarios' own duration and warm-up)
with the ``sequential`` executor in this process, so that one core does all the work and every
second of it is counted (core-hours = wall-clock hours here), and times each part by wrapping the
runner's own functions:

  episode:  SUMO step, observation, planning (the base planner), fallback (``fallback.decide``),
            control (tracking + vehicle model + moveToXY)   -- from the episodes' own step clocks
  overhead: start-up (planner build, SUMO start/close, warm-up + insertion + lead-in, planner
            initialize), the expert reference of the scene, scoring, writing traces/plans/rows,
            the matrix's own bookkeeping (maps, manifest, results.parquet)

Ego-miles per core-hour of a planner = its cells' miles / (its cells' time + its share of the
scene references it used, split evenly among the cells that read the scene's reference). It also
runs the bare SUMO step (plain simulationStep over the closed-loop window, SUMO driving the ego,
nothing read) of every scene in the same run and prints the whole ml+fallback step / bare step,
and the ceiling: the miles per core-hour a planner's cells would reach if planning, the fallback,
control, scoring and writing cost nothing (its SUMO steps, observation, start and warm-up only).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # run as a script from anywhere

from bench.step import bare_step_ms  # noqa: E402


class Timers:
    """Seconds per (cell key, part); ``current`` is the cell being run."""

    def __init__(self) -> None:
        self.t: dict[tuple, dict[str, float]] = defaultdict(lambda: defaultdict(float))
        self.current: tuple = ("matrix",)
        self.episodes: dict[tuple, object] = {}
        self.reference_depth = 0

    def add(self, part: str, dt: float) -> None:
        self.t[self.current][part] += dt

    def wrap(self, obj, name: str, part: str):
        """Replace ``obj.name`` by a timed version (returns the original, to restore)."""
        orig = getattr(obj, name)
        timers = self

        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return orig(*a, **kw)
            finally:
                timers.add(part, time.perf_counter() - t0)

        setattr(obj, name, timed)
        return orig


@contextlib.contextmanager
def instrumented(timers: Timers):
    """Wrap the runner's functions with timers for the duration of the block."""
    import sncosim.fallback as fb_pkg
    import sncosim.planners.fallback as pfb
    import sncosim.runner.cell as cell
    import sncosim.runner.episode as episode
    import sncosim.runner.task as task
    from sncosim.sumo.session import SumoSession

    restore = []

    def wrap(obj, name, part):
        if hasattr(obj, name):
            restore.append((obj, name, timers.wrap(obj, name, part)))

    wrap(pfb, "decide", "fallback")
    wrap(pfb.FallbackPlanner, "initialize", "startup: fallback context")
    wrap(SumoSession, "__enter__", "startup: SUMO start")
    wrap(SumoSession, "close", "startup: SUMO close")
    wrap(episode, "start_episode", "startup: warm-up + insertion + lead-in")
    wrap(cell, "make_planner", "startup: build planner")
    for name in ("planner_for", "worker_planner"):  # per-worker planner cache (after the throughput work)
        wrap(cell, name, "startup: build planner")
    wrap(cell, "score", "score")
    wrap(cell, "trace_frame", "write: build trace")
    wrap(cell, "plans_frame", "write: build plans")
    wrap(cell, "atomic_write_parquet", "write: parquet")
    wrap(cell, "write_compressed", "write: parquet")  # the code before the compact format (format 1)
    wrap(cell, "write_trace", "write: parquet")
    wrap(cell, "write_plans", "write: parquet")
    del fb_pkg

    # the expert reference: its own bucket, and its episode is not the cell's
    orig_ref = cell.reference_ego

    def reference(*a, **kw):
        t0 = time.perf_counter()
        timers.reference_depth += 1
        try:
            return orig_ref(*a, **kw)
        finally:
            timers.reference_depth -= 1
            timers.add("reference", time.perf_counter() - t0)

    cell.reference_ego = reference
    restore.append((cell, "reference_ego", orig_ref))

    # the episodes (their step clocks)
    for name in ("run_episode", "run_expert"):
        orig = getattr(cell, name)

        def captured(*a, _orig=orig, **kw):
            ep = _orig(*a, **kw)
            if timers.reference_depth == 0:
                timers.episodes[timers.current] = ep
            return ep

        setattr(cell, name, captured)
        restore.append((cell, name, orig))

    # which cell is running
    orig_run_task = task.run_task

    def run_task(t):
        timers.current = (t.scene.scene_id, t.planner)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            return orig_run_task(t)
        finally:
            timers.add("cell total", time.perf_counter() - t0)
            timers.add("cell cpu", time.process_time() - c0)
            timers.current = ("matrix",)

    task.run_task = run_task
    restore.append((task, "run_task", orig_run_task))
    try:
        yield
    finally:
        for obj, name, orig in reversed(restore):
            setattr(obj, name, orig)


STEP_PARTS = ("sumo", "observe", "plan", "fallback", "control")
OVERHEAD_PARTS = ("startup: build planner", "startup: SUMO start", "startup: warm-up + insertion + lead-in",
                  "startup: fallback context", "startup: SUMO close", "reference", "score", "write: build trace",
                  "write: build plans", "write: parquet")


def split_cell(parts: dict[str, float], ep) -> dict[str, float]:
    """One cell's seconds per part (episode step parts from its clock, fallback out of planning)."""
    out = {p: parts.get(p, 0.0) for p in OVERHEAD_PARTS}
    if ep is not None:
        n = len(ep.log.times)
        t = ep.timing
        out["sumo"] = t.sumo_ms * n / 1e3
        out["observe"] = t.observe_ms * n / 1e3
        out["control"] = t.control_ms * n / 1e3
        out["fallback"] = parts.get("fallback", 0.0)
        out["plan"] = max(t.plan_ms * n / 1e3 - out["fallback"], 0.0)
    known = sum(out.values())
    # initialize of non-fallback planners, SUMO start inside the episode clock etc.
    out["other"] = max(parts.get("cell total", 0.0) - known, 0.0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=["intersection", "grid", "arterial"])
    ap.add_argument("--scenes", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--seeds", "--seed", dest="seeds", type=int, nargs="+", default=[1],
                    help="seeds of every scene (several: later cells reuse what a worker keeps per network)")
    ap.add_argument("--planners", nargs="+", default=["ml", "ml+fallback", "idm", "expert"])
    ap.add_argument("--out", default=None, help="results folder (default: a temporary one, removed)")
    ap.add_argument("--no-bare", action="store_true", help="skip the bare SUMO step runs")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import expand_cells, parse_matrix

    raw = {"name": "throughput", "scenarios": [str(REPO / "scenarios" / f"{s}.toml") for s in args.scenarios],
           "planners": list(args.planners), "seeds": list(args.seeds), "scenes": list(args.scenes)}
    spec = parse_matrix(raw, "bench", REPO)
    cells = expand_cells(spec)
    out = Path(args.out or tempfile.mkdtemp(prefix="sncosim-throughput-"))
    if out.exists():
        shutil.rmtree(out)
    timers = Timers()
    t0, c0 = time.perf_counter(), time.process_time()
    with instrumented(timers):
        run = run_matrix(spec, out, executor="sequential", progress=False, report=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    df = run.results
    print(f"{len(cells)} cells ({', '.join(args.scenarios)}; scenes {args.scenes}, seeds {args.seeds}; "
          f"{', '.join(args.planners)}), sequential, 1 core: {wall:.1f} s wall, {cpu:.1f} s CPU, "
          f"{run.failed} failed")
    print("mi/core-h: miles per hour of wall time of this one process (on a busy machine, mi/CPU-h: "
          "per hour of its CPU time, the steadier figure)")

    # per cell split; the reference is shared evenly among the cells of the scene that used one
    split = {}
    for c in cells:
        key = (c.scene.scene_id, c.planner)
        split[key] = split_cell(timers.t.get(key, {}), timers.episodes.get(key))
    ref_by_scene = defaultdict(float)
    users = defaultdict(list)
    for (sid, p), s in split.items():
        ref_by_scene[sid] += s["reference"]
        if p != "expert":
            users[sid].append((sid, p))
    for sid, keys in users.items():
        for k in keys:
            split[k]["reference"] = ref_by_scene[sid] / len(keys)
    for (_sid, p), s in split.items():
        if p == "expert":
            s["reference"] = 0.0

    matrix_s = wall - sum(timers.t[k].get("cell total", 0.0) for k in split)
    parts = [*STEP_PARTS, *OVERHEAD_PARTS, "other"]
    print(f"\n{'planner':<14}{'cells':>6}{'miles':>8}{'core-s':>8}{'mi/core-h':>11}{'cpu-s':>8}{'mi/CPU-h':>10}  "
          f"{'episode %':>9}{'overhead %':>11}")
    totals = defaultdict(float)
    for p in args.planners:
        keys = [k for k in split if k[1] == p]
        sub = df[df["planner"] == p]
        miles = float(sub["miles"].sum())
        secs = sum(sum(split[k].values()) for k in keys)
        step = sum(split[k][x] for k in keys for x in STEP_PARTS)
        # CPU: the cells' own, plus the reference share scaled by the cells' CPU/wall ratio
        cell_wall = sum(timers.t[k].get("cell total", 0.0) for k in keys)
        cell_cpu = sum(timers.t[k].get("cell cpu", 0.0) for k in keys)
        cpu_s = cell_cpu * secs / cell_wall if cell_wall else float("nan")
        for k in keys:
            for x in parts:
                totals[(p, x)] += split[k][x]
        print(f"{p:<14}{len(keys):>6}{miles:>8.2f}{secs:>8.1f}{miles / (secs / 3600):>11.0f}"
              f"{cpu_s:>8.1f}{miles / (cpu_s / 3600):>10.0f}  "
              f"{100 * step / secs:>8.0f}%{100 * (secs - step) / secs:>10.0f}%")
    all_miles = float(df["miles"].sum())
    print(f"{'all':<14}{len(cells):>6}{all_miles:>8.2f}{wall:>8.1f}{all_miles / (wall / 3600):>11.0f}"
          f"{cpu:>8.1f}{all_miles / (cpu / 3600):>10.0f}  "
          f"(matrix bookkeeping {matrix_s:.1f} s)")

    print("\nseconds per part (all cells of the planner)")
    print(f"{'part':<40}" + "".join(f"{p:>13}" for p in args.planners))
    for x in parts:
        print(f"{x:<40}" + "".join(f"{totals[(p, x)]:>13.2f}" for p in args.planners))

    # what no planner or fallback speed-up can beat: the cell's SUMO work (closed-loop steps with
    # the ego moved by the harness, observation, start and warm-up) at zero planning cost
    print("\nceiling at zero planning, fallback, control, scoring and writing cost (mi/core-h)")
    print(f"{'':<40}" + "".join(f"{p:>13}" for p in args.planners))
    sumo_parts = ("sumo", "observe", "startup: SUMO start", "startup: SUMO close")
    for label, extra in (("SUMO steps + observation + warm-up", ("startup: warm-up + insertion + lead-in",)),
                         ("the same with the warm-up shared (free)", ())):
        row = f"{label:<40}"
        for p in args.planners:
            secs = sum(totals[(p, x)] for x in (*sumo_parts, *extra))
            miles = float(df.loc[df["planner"] == p, "miles"].sum())
            row += f"{miles / (secs / 3600):>13.0f}" if secs > 0 else f"{'-':>13}"
        print(row)

    if not args.no_bare:
        from dataclasses import replace

        print("\nwhole step / bare SUMO step, same scene, same run (ms per step)")
        print(f"{'scene':<20}{'bare':>8}" + "".join(f"{p:>13}" for p in args.planners if p != "expert")
              + f"{'ratio ml+fb':>13}")
        ratios = []
        for c in cells:
            if c.planner != args.planners[0]:
                continue
            sid = c.scene.scene_id
            bare, _ = bare_step_ms(replace(c.scene))
            row = f"{sid:<20}{bare:>8.3f}"
            whole = {}
            for p in args.planners:
                if p == "expert":
                    continue
                ep = timers.episodes.get((sid, p))
                s = split.get((sid, p))
                n = len(ep.log.times) if ep is not None else 0
                whole[p] = 1e3 * sum(s[x] for x in STEP_PARTS) / n if n else float("nan")
                row += f"{whole[p]:>13.3f}"
            if "ml+fallback" in whole:
                ratios.append(whole["ml+fallback"] / bare)
                row += f"{ratios[-1]:>12.1f}x"
            print(row)
        if ratios:
            print(f"ml+fallback step / bare SUMO step: median {statistics.median(ratios):.1f}x, "
                  f"max {max(ratios):.1f}x over {len(ratios)} scenes")

    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
