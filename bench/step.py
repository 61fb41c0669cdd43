"""Time per closed-loop step for `idm`, split into SUMO step / observation / planning / control,
beside the bare SUMO step on the same scene in the same run.

    python bench/step.py [--scenario scenarios/intersection.toml] [--scene 0] [--repeats 3]

Bare = the same scene with SUMO driving the ego and nothing read (plain simulationStep), timed
over the same simulated window. The observation is also split into reading the frame from libsumo
(FrameReader.read) and building the Observation (build_observation), in CPU ms per step
(time.process_time: the machine may be shared). Target (issue #2): observation + control add no more than the
bare SUMO step itself, i.e. (bare + observe + control) / bare <= 2.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parent.parent


def bare_step_ms(scene) -> tuple[float, float]:
    """Mean ms per plain simulationStep over the closed-loop window, and the mean vehicle count."""
    import libsumo

    from sncosim.runner.episode import start_episode, sumo_config
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.session import SumoSession

    roadmap = load_roadmap(str(scene.network))
    route = roadmap.route(scene.ego_route)
    with SumoSession(sumo_config(scene)) as sim:
        start_episode(sim, scene, roadmap, route)  # warm-up, insertion, lead-in
        n = int(round(scene.duration_s / scene.step_s))
        counts = []
        t0 = time.perf_counter()
        for _ in range(n):
            sim.step()
        elapsed = time.perf_counter() - t0
        counts.append(libsumo.vehicle.getIDCount())
    return 1e3 * elapsed / n, statistics.mean(counts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "intersection.toml"))
    ap.add_argument("--scene", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    import sncosim.runner.episode as episode
    from sncosim.planners.registry import make_planner
    from sncosim.runner.episode import run_episode
    from sncosim.scenario import load_scenes
    from sncosim.sumo import observe

    cpu = {"read": 0.0, "build": 0.0}

    def timed(fn, key):
        def wrapper(*a, **kw):
            t0 = time.process_time()
            try:
                return fn(*a, **kw)
            finally:
                cpu[key] += time.process_time() - t0
        return wrapper

    scene = load_scenes(args.scenario)[args.scene]
    scene = replace(scene, duration_s=max(scene.duration_s, 25.0))
    rows = []
    read0, build0 = observe.FrameReader.read, episode.build_observation
    observe.FrameReader.read, episode.build_observation = timed(read0, "read"), timed(build0, "build")
    try:
        for _ in range(args.repeats):
            bare, vehicles = bare_step_ms(scene)
            cpu.update(read=0.0, build=0.0)
            ep = run_episode(scene, make_planner("idm"))
            n = len(ep.log.times)
            rows.append((bare, vehicles, ep.timing, n, 1e3 * cpu["read"] / n, 1e3 * cpu["build"] / n))
    finally:
        observe.FrameReader.read, episode.build_observation = read0, build0
    med = lambda xs: statistics.median(xs)  # noqa: E731
    bare = med([r[0] for r in rows])
    t_sumo = med([r[2].sumo_ms for r in rows])
    t_obs = med([r[2].observe_ms for r in rows])
    t_plan = med([r[2].plan_ms for r in rows])
    t_ctrl = med([r[2].control_ms for r in rows])
    print(f"scene {scene.scene_id}: {rows[0][3]} closed-loop steps, ~{rows[0][1]:.0f} vehicles in the network, "
          f"median of {args.repeats} runs")
    print(f"  bare SUMO step          {bare:7.3f} ms")
    print(f"  closed loop: SUMO step  {t_sumo:7.3f} ms")
    print(f"               observe    {t_obs:7.3f} ms")
    print(f"                 read frame (CPU)        {med([r[4] for r in rows]):7.3f} ms")
    print(f"                 build_observation (CPU) {med([r[5] for r in rows]):7.3f} ms")
    print(f"               plan (idm) {t_plan:7.3f} ms")
    print(f"               control    {t_ctrl:7.3f} ms")
    ratio = (bare + t_obs + t_ctrl) / bare
    print(f"  (bare + observe + control) / bare = {ratio:.2f}  (target <= 2.0)")
    print(f"  whole step / bare = {(t_sumo + t_obs + t_plan + t_ctrl) / bare:.2f}")


if __name__ == "__main__":
    main()
