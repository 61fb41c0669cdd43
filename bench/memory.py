"""Peak RSS of one worker over thousands of short cells (issue #14: flat, < 10 % growth).

    PYTHONPATH=. python bench/memory.py [--cells 3000] [--planner idm] [--duration 4] [--warmup 10]
                                        [--at 100 1000 2000 3000] [--out DIR]

Runs ``--cells`` cells one after the other in this process, as one matrix worker runs them
(sncosim.runner.cell.run_cell: episode, scoring, trace and plans written to a results folder):
every scene of the shipped scenarios except bologna in turn, with the expert cell of each scene
first (it writes the scene's reference), then ``--planner``; each scene shortened to
``--warmup`` s of warm-up and ``--duration`` s of closed loop. At each of ``--at`` cells it prints
the peak RSS (getrusage ru_maxrss, MiB), the current RSS (/proc/self/statm, MiB), CPU seconds so
far and the cells that failed; at the end the growth of the peak and the current RSS from the
first checkpoint to the last. The results folder is a temporary one unless ``--out``.
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("intersection", "grid", "arterial", "unsignalized", "intersection_redlight")


def rss_mib() -> tuple[float, float]:
    """(peak, current) resident set size of this process in MiB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    with open("/proc/self/statm") as f:
        current = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    return peak, current


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=3000)
    ap.add_argument("--planner", default="idm")
    ap.add_argument("--duration", type=float, default=4.0, help="closed-loop s per cell")
    ap.add_argument("--warmup", type=float, default=10.0, help="SUMO warm-up s per cell")
    ap.add_argument("--at", type=int, nargs="+", default=[100, 1000, 2000, 3000])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()

    from sncosim.planners.expert import EXPERT_NAME
    from sncosim.runner.cell import run_cell
    from sncosim.scenario import load_scenes

    scenes = [replace(s, duration_s=args.duration, warmup_s=args.warmup)
              for name in SCENARIOS for s in load_scenes(ROOT / "scenarios" / f"{name}.toml")]
    out = Path(args.out or tempfile.mkdtemp(prefix="sncosim-bench-memory-"))
    at = sorted(n for n in set(args.at) if n <= args.cells)
    marks = []
    failed = 0
    c0, t0 = time.process_time(), time.perf_counter()
    print(f"{args.cells} cells ({args.planner} after each scene's expert), {len(scenes)} scenes in turn, "
          f"{args.warmup:g} s warm-up + {args.duration:g} s each -> {out}", flush=True)
    print(f"{'cells':>7}{'peak RSS MiB':>14}{'RSS MiB':>10}{'CPU s':>9}{'wall s':>9}{'failed':>8}", flush=True)
    for n in range(1, args.cells + 1):
        k = (n - 1) // 2  # expert and planner alternate: scene k % len(scenes), round k // len(scenes)
        scene = scenes[k % len(scenes)]
        # each round of the scenes goes to a fresh sub-folder, so every expert cell runs again
        sub = out / f"round{k // len(scenes)}"
        planner = EXPERT_NAME if n % 2 == 1 else args.planner
        row = run_cell(scene, planner, sub)
        failed += row["status"] != "ok"
        if n in at:
            gc.collect()
            peak, cur = rss_mib()
            marks.append((n, peak, cur))
            print(f"{n:>7}{peak:>14.1f}{cur:>10.1f}{time.process_time() - c0:>9.1f}{time.perf_counter() - t0:>9.1f}"
                  f"{failed:>8}", flush=True)
        if k // len(scenes) >= 1:  # keep the disk use bounded: the previous round is done
            shutil.rmtree(out / f"round{k // len(scenes) - 1}", ignore_errors=True)
    if len(marks) > 1:
        (n0, p0, r0), (n1, p1, r1) = marks[0], marks[-1]
        print(f"growth from {n0} to {n1} cells: peak RSS {100 * (p1 / p0 - 1):+.1f} %, "
              f"current RSS {100 * (r1 / r0 - 1):+.1f} % (target < 10 %)")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
