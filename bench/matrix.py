"""Matrix throughput: the same >= 200 tiny cells with --workers 1 and --workers N (local executor).

    python bench/matrix.py [--cells 200] [--workers 2] [--duration 5] [--out /tmp/sncosim-bench]

Prints cells/min for both runs, the throughput ratio, and the peak RSS of each worker process
(from the rows' peak_rss_mb, the worker's ru_maxrss after each cell).
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

from sncosim.runner.matrix import run_matrix
from sncosim.runner.spec import expand_cells, parse_matrix

REPO = Path(__file__).resolve().parent.parent


def bench_spec(folder: Path, cells: int, duration_s: float, warmup_s: float):
    egos = 4  # the intersection scenario has 4 ego entries; planners idm and expert
    seeds = list(range(1, math.ceil(cells / (2 * egos)) + 1))
    raw = {"name": "bench", "scenarios": [str(REPO / "scenarios" / "intersection.toml")],
           "planners": ["idm", "expert"], "seeds": seeds, "duration_s": duration_s, "warmup_s": warmup_s}
    return parse_matrix(raw, "bench", folder)


def run_once(spec, out: Path, workers: int) -> tuple[float, object]:
    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    run = run_matrix(spec, out, executor="local", workers=workers, progress=False, report=False)
    return time.perf_counter() - t0, run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=5.0, help="scene duration (s)")
    ap.add_argument("--warmup", type=float, default=10.0, help="SUMO warm-up before the ego departs (s)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="sncosim-bench-"))
    spec = bench_spec(out, args.cells, args.duration, args.warmup)
    n = len(expand_cells(spec))
    print(f"{n} cells (intersection, idm + expert, {args.duration:g} s scenes, {args.warmup:g} s warm-up)")
    res = {}
    for w in (1, args.workers):
        wall, run = run_once(spec, out / f"w{w}", w)
        df = run.results
        rss = df.groupby("worker_pid")["peak_rss_mb"].max()
        res[w] = n / wall * 60
        print(f"--workers {w}: {wall:6.1f} s  {res[w]:6.1f} cells/min  failed {run.failed}  "
              f"mean cell {df['cell_wall_s'].mean():.2f} s  workers used {len(rss)}  "
              f"peak RSS per worker: max {rss.max():.0f} MiB, median {rss.median():.0f} MiB")
    print(f"throughput ratio --workers {args.workers} / --workers 1: {res[args.workers] / res[1]:.2f}x")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
