"""The drift micro-test in closed loop: heading creep and lateral offset of ``ml`` on a straight road.

    PYTHONPATH=. python scripts/ml_drift.py [--checkpoint CKPT] [--speed 22] [--seed 91] [--duration 20]

builds a one-lane ``netgenerate`` grid the model never saw (``sncosim networks generate`` with that
seed and speed; :func:`sncosim.ml.drift.straight_scene`), runs ``ml`` alone along its straight middle
row and prints :func:`sncosim.ml.drift.lane_keeping` (lateral offset from the route centre line and
heading error on straight route parts), the end reason and the mean speed.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path


def run_straight(planner, out_dir: Path, speed: float = 22.0, seed: int = 91, duration_s: float = 20.0):
    """(LaneKeeping, Episode) of ``planner`` on the straight row of a generated grid."""
    from sncosim.ml.drift import lane_keeping, straight_scene
    from sncosim.runner.episode import run_episode

    scene = straight_scene(out_dir, speed, seed, duration_s)
    ep = run_episode(scene, planner)
    return lane_keeping(ep.log.ego, ep.log.route_centerline), ep


def main(argv: list[str] | None = None) -> int:
    import torch

    from sncosim.planners.ml import MLPlanner

    ap = argparse.ArgumentParser(prog="scripts/ml_drift.py", description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default="")
    ap.add_argument("--speed", type=float, default=22.0)
    ap.add_argument("--seed", type=int, default=91)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--out", default="/tmp/sncosim-drift")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    lk, ep = run_straight(MLPlanner(args.checkpoint or None), Path(args.out), args.speed, args.seed, args.duration)
    e = ep.log.ego
    print(json.dumps({**asdict(lk), "end_reason": ep.end_reason, "v_mean": float(e[:, 3].mean()),
                      "theta_first": float(e[0, 2]), "theta_last": float(e[-1, 2])}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
