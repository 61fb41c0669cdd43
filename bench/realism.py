"""Closed-loop realism of SUMO's background traffic around the ego (issue #9, items 4 and 6).

    python bench/realism.py [--scenarios intersection grid arterial] [--seeds 1 2 3 4]
                            [--planners idm expert] [--workers 2] [--json /tmp/realism.json]

Runs every scene of the scenarios with those seeds (all their ego routes) for each planner and
counts, over the agents logged near the ego (vehicles only; pedestrians excluded):
- agent-steps: pairs of consecutive steps in which the same vehicle is logged;
- lateral jumps: agent-steps whose displacement perpendicular to the vehicle's heading exceeds
  LATERAL_JUMP_M in one 0.1 s step (an instantaneous lane change);
- overlaps: (step, vehicle) pairs whose box intersects the ego's box by more than
  OVERLAP_AREA_M2, and the steps with at least one;
- struck while stationary: overlap episodes (maximal runs of overlapping steps of one vehicle)
  that began while the ego stood (< STATIONARY_MPS) and the vehicle moved (> STATIONARY_MPS),
  split by whether SUMO reported a collision between the two (SUMO "reacting" at least by
  seeing it) or not (SUMO's driver drove into an obstacle it did not perceive);
- the ego's largest |jerk| and the steps above VehicleParams.max_jerk (planner-driven egos);
- where SUMO has the moved ego: distance (m) between SUMO's front bumper and the vehicle
  model's, at every planning step off junctions (median and max; planner-driven egos);
- SUMO's mean step time in the closed loop (ms; timing.sumo_ms, includes the ego's move).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LATERAL_JUMP_M = 1.0  # m perpendicular to the heading in one step (issue #9: target none above 1 m)
OVERLAP_AREA_M2 = 1e-3  # m^2 of box intersection that counts as an overlap (not a touch)
STATIONARY_MPS = 0.1  # m/s


def lateral_steps(agents) -> tuple[int, np.ndarray]:
    """(agent-steps, |lateral displacement| per agent-step) of the vehicles in an AgentTable."""
    keep = np.asarray(agents.kind, dtype=object) != "pedestrian"
    ids = np.asarray(agents.id, dtype=object)[keep]
    step = np.asarray(agents.step, dtype=int)[keep]
    x, y, th = (np.asarray(c, dtype=float)[keep] for c in (agents.x, agents.y, agents.theta))
    order = np.lexsort((step, ids))
    ids, step, x, y, th = ids[order], step[order], x[order], y[order], th[order]
    same = (ids[1:] == ids[:-1]) & (step[1:] == step[:-1] + 1)
    dx, dy = np.diff(x), np.diff(y)
    lat = np.abs(-np.sin(th[:-1]) * dx + np.cos(th[:-1]) * dy)
    return int(same.sum()), lat[same]


def overlaps(log) -> list[tuple[int, str]]:
    """(step, vehicle id) pairs whose boxes intersect the ego's by more than OVERLAP_AREA_M2."""
    import shapely

    from sncosim.metrics.footprints import agent_footprints, ego_footprints

    ag = log.agents
    if len(ag.step) == 0:
        return []
    keep = np.asarray(ag.kind, dtype=object) != "pedestrian"
    step = np.asarray(ag.step, dtype=int)
    area = shapely.area(shapely.intersection(ego_footprints(log)[step], agent_footprints(log)))
    hit = np.nonzero(keep & (area > OVERLAP_AREA_M2))[0]
    return [(int(step[k]), str(ag.id[k])) for k in hit]


def struck_while_stationary(log, pairs: list[tuple[int, str]]) -> tuple[int, int]:
    """(overlap episodes begun by a moving vehicle at a standing ego that SUMO did not report,
    those it did report)."""
    v_of = {(int(s), str(i)): float(v) for s, i, v in zip(log.agents.step, log.agents.id, log.agents.v)}
    by_id: dict[str, list[int]] = defaultdict(list)
    for s, i in pairs:
        by_id[i].append(s)
    reported = {other for _, other in log.sumo_collisions}
    unseen = seen = 0
    for vid, steps in by_id.items():
        steps.sort()
        starts = [s for n, s in enumerate(steps) if n == 0 or steps[n - 1] != s - 1]
        for s in starts:
            if log.ego[s, 3] < STATIONARY_MPS and v_of.get((s, vid), 0.0) > STATIONARY_MPS:
                if vid in reported:
                    seen += 1
                else:
                    unseen += 1
    return unseen, seen


def sumo_ego_front() -> tuple[float, float]:
    """Where SUMO's lane model has the ego's front bumper: its lane position and lateral offset
    mapped back to x, y (getPosition echoes the moveToXY target and would hide a clamp)."""
    import libsumo

    veh, sim = libsumo.vehicle, libsumo.simulation
    lane = veh.getLaneID("ego")
    edge, _, idx = lane.rpartition("_")
    pos, length = veh.getLanePosition("ego"), libsumo.lane.getLength(lane)
    p0 = sim.convert2D(edge, min(max(pos - 0.5, 0.0), length - 1.0), int(idx))
    p1 = sim.convert2D(edge, min(max(pos - 0.5, 0.0), length - 1.0) + 1.0, int(idx))
    cx, cy = sim.convert2D(edge, min(pos, length), int(idx))
    ux, uy = np.subtract(p1, p0) / max(float(np.hypot(*np.subtract(p1, p0))), 1e-9)
    lat = veh.getLateralLanePosition("ego")
    return cx - uy * lat, cy + ux * lat


class PositionSpy:
    """Wraps a planner; at each planning step records how far SUMO's ego front bumper (its lane
    position and lateral offset) is from the vehicle model's (m): both are the state after the
    last step. Internal junction lanes are skipped (convert2D needs a normal edge)."""

    def __init__(self, planner) -> None:
        self.inner, self.name, self.errors = planner, planner.name, []

    def initialize(self, init) -> None:
        self.inner.initialize(init)

    def plan(self, obs):
        import libsumo

        e, front = obs.ego, obs.vehicle.front_from_rear_axle
        if not libsumo.vehicle.getLaneID("ego").startswith(":"):
            sx, sy = sumo_ego_front()
            self.errors.append(float(np.hypot(sx - e.x - front * np.cos(e.theta), sy - e.y - front * np.sin(e.theta))))
        return self.inner.plan(obs)


def measure(task: tuple[str, int, str]) -> dict:
    """Run one scene (scenario file, scene index, planner) and measure it."""
    from sncosim.planners.registry import make_planner
    from sncosim.runner.episode import run_episode, run_expert
    from sncosim.scenario import load_scenes

    path, index, planner = task
    scene = load_scenes(path)[index]
    t0 = time.perf_counter()
    spy = None if planner == "expert" else PositionSpy(make_planner(planner))
    ep = run_expert(scene) if spy is None else run_episode(scene, spy)
    err = np.asarray(spy.errors[1:] if spy else [0.0])  # the first plan precedes the first move
    log = ep.log
    n_steps, lat = lateral_steps(log.agents)
    pairs = overlaps(log)
    unseen, seen = struck_while_stationary(log, pairs)
    jerk = np.abs(log.ego[1:, 6])
    return {
        "scenario": Path(path).stem, "scene": scene.scene_id, "planner": planner, "steps": len(log.times),
        "agent_steps": n_steps, "lateral_jumps": int((lat > LATERAL_JUMP_M).sum()),
        "max_lateral_step_m": float(lat.max()) if len(lat) else 0.0,
        "overlap_pairs": len(pairs), "overlap_steps": len({s for s, _ in pairs}),
        "struck_unseen": unseen, "struck_seen": seen, "sumo_collisions": len(log.sumo_collisions),
        "max_abs_jerk": float(jerk.max()) if len(jerk) else 0.0,
        "jerk_over_bound": int((jerk > log.vehicle.max_jerk + 1e-6).sum()),
        "pos_err_median_m": float(np.median(err)), "pos_err_max_m": float(err.max()),
        "sumo_ms": ep.timing.sumo_ms, "wall_s": time.perf_counter() - t0,
    }


SUMS = ("steps", "agent_steps", "lateral_jumps", "overlap_pairs", "overlap_steps", "struck_unseen", "struck_seen",
        "sumo_collisions", "jerk_over_bound")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["intersection", "grid", "arterial"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4])
    ap.add_argument("--planners", nargs="+", default=["idm", "expert"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default="", help="write the per-scene rows here")
    args = ap.parse_args()

    from sncosim.scenario import load_scenes

    tasks = []
    for name in args.scenarios:
        path = str(ROOT / "scenarios" / f"{name}.toml")
        for k, sc in enumerate(load_scenes(path)):
            if sc.seed in args.seeds:
                tasks += [(path, k, p) for p in args.planners]
    with ProcessPoolExecutor(args.workers, max_tasks_per_child=1) as pool:
        rows = list(pool.map(measure, tasks))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["scenario"], r["planner"])].append(r)
        groups[("all", r["planner"])].append(r)
    print(f"{len(rows)} episodes: scenarios {' '.join(args.scenarios)}, seeds {args.seeds}, "
          f"planners {' '.join(args.planners)}")
    head = ("scenario", "planner", "scenes", "agent-steps", "lat>1m", "max lat m", "overlap pairs", "overlap steps",
            "struck unseen", "struck seen", "max|jerk|", "jerk>bound", "pos err med/max m", "SUMO ms")
    print(" | ".join(head))
    for (scn, pl), rs in groups.items():
        s = {k: sum(r[k] for r in rs) for k in SUMS}
        print(" | ".join(str(c) for c in (
            scn, pl, len(rs), s["agent_steps"], s["lateral_jumps"], f"{max(r['max_lateral_step_m'] for r in rs):.2f}",
            s["overlap_pairs"], s["overlap_steps"], s["struck_unseen"], s["struck_seen"],
            f"{max(r['max_abs_jerk'] for r in rs):.1f}", s["jerk_over_bound"],
            f"{np.median([r['pos_err_median_m'] for r in rs]):.3f}/{max(r['pos_err_max_m'] for r in rs):.2f}",
            f"{np.mean([r['sumo_ms'] for r in rs]):.2f}")))


if __name__ == "__main__":
    main()
