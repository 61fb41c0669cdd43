"""Matrix throughput: the same >= 200 tiny cells with --workers 1 and --workers N (local executor).

    python bench/matrix.py [--cells 200] [--workers 2] [--duration 5] [--out /tmp/sncosim-bench]
                           [--max-tasks-per-child 25] [--only-workers N]

Prints cells/min for both runs, the throughput ratio, and the peak RSS of each worker process
(from the rows' peak_rss_mb, the worker's ru_maxrss after each cell): its largest value and its
growth from the worker's 5th cell to its last (the first cells load the modules and the map).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sncosim.runner.matrix import run_matrix
from sncosim.runner.spec import expand_cells, parse_matrix

REPO = Path(__file__).resolve().parent.parent


def bench_spec(folder: Path, cells: int, duration_s: float, warmup_s: float):
    egos = 4  # the intersection scenario has 4 ego entries; planners idm and expert
    seeds = list(range(1, math.ceil(cells / (2 * egos)) + 1))
    raw = {"name": "bench", "scenarios": [str(REPO / "scenarios" / "intersection.toml")],
           "planners": ["idm", "expert"], "seeds": seeds, "duration_s": duration_s, "warmup_s": warmup_s}
    return parse_matrix(raw, "bench", folder)


RSS_BASE_CELL = 5  # a worker's RSS growth is counted from its 5th cell (imports, maps, caches come first)


def rss_growth(df) -> tuple[float, int]:
    """Largest growth (%) of a worker's peak RSS from its RSS_BASE_CELL-th cell to its last, and the
    most cells one worker ran. A peak never decreases, so a worker's rows sorted by it are in the
    order the worker ran them."""
    worst, most = 0.0, 0
    for _, g in df.groupby("worker_pid"):
        r = np.sort(g["peak_rss_mb"].to_numpy())
        most = max(most, len(r))
        if len(r) > RSS_BASE_CELL:
            worst = max(worst, 100.0 * (r.max() / r[RSS_BASE_CELL - 1] - 1.0))
    return worst, most


def run_once(spec, out: Path, workers: int, max_tasks_per_child: int) -> tuple[float, object]:
    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    run = run_matrix(spec, out, executor="local", workers=workers, progress=False, report=False,
                     max_tasks_per_child=max_tasks_per_child)
    return time.perf_counter() - t0, run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=5.0, help="scene duration (s)")
    ap.add_argument("--warmup", type=float, default=10.0, help="SUMO warm-up before the ego departs (s)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--max-tasks-per-child", type=int, default=25, help="cells a worker runs before it is replaced")
    ap.add_argument("--only-workers", type=int, default=None, help="run only this --workers value")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="sncosim-bench-"))
    spec = bench_spec(out, args.cells, args.duration, args.warmup)
    n = len(expand_cells(spec))
    print(f"{n} cells (intersection, idm + expert, {args.duration:g} s scenes, {args.warmup:g} s warm-up)")
    res = {}
    for w in ((args.only_workers,) if args.only_workers else (1, args.workers)):
        wall, run = run_once(spec, out / f"w{w}", w, args.max_tasks_per_child)
        df = run.results
        rss = df.groupby("worker_pid")["peak_rss_mb"].max()
        res[w] = n / wall * 60
        print(f"--workers {w}: {wall:6.1f} s  {res[w]:6.1f} cells/min  failed {run.failed}  "
              f"mean cell {df['cell_wall_s'].mean():.2f} s  workers used {len(rss)}  "
              f"peak RSS per worker: max {rss.max():.0f} MiB, median {rss.median():.0f} MiB")
        growth, most = rss_growth(df)
        print(f"  most cells in one worker {most}; peak RSS growth from a worker's cell {RSS_BASE_CELL} to its last: "
              f"<= {growth:.1f} %")
    if len(res) < 2:
        return 0
    print(f"throughput ratio --workers {args.workers} / --workers 1: {res[args.workers] / res[1]:.2f}x")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
