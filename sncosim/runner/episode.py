"""One closed-loop scene: SUMO + observation + planner (+ fallback) + controller, step by step.

The step (10 Hz), as numbered in DESIGN.md:
  1. read the raw SUMO frame            (sumo.observe.FrameReader)
  2. build the Observation              (sumo.observe.build_observation, pure)
  3. log the ego and the agents nearby
  4. plan (the fallback, if any, runs inside the planner wrapper)
  5. track the plan with the vehicle model (control.track / step_vehicle)
  6. move the ego in SUMO (moveToXY) and step SUMO
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from sncosim.control import VehicleState, step_vehicle, track
from sncosim.planners.base import Planner, PlannerInit
from sncosim.scenario import Scene
from sncosim.sumo import ego as ego_mod
from sncosim.sumo.observe import HISTORY_STEPS, FrameReader, RawFrame, build_observation
from sncosim.sumo.roadmap import load_roadmap
from sncosim.sumo.session import SumoSession
from sncosim.types import AgentTable, EpisodeLog, VehicleParams

INSERTION_TIMEOUT_S = 60.0  # s the ego may wait for a free insertion spot
ROUTE_END_MARGIN_M = 3.0  # m before the route's end where the episode counts as completed
LOG_RADIUS_M = 60.0  # agents logged within this distance of the ego
# SUMO drives the freshly inserted ego this long before the planner takes over: insertion can
# place it right behind a leader (2.3 m at 14 m/s seen on the arterial); 3 s lets SUMO's driver
# open the gap, and the last second becomes the history the planner sees.
LEAD_IN_S = 3.0


@dataclass(frozen=True)
class StepTiming:
    """Mean wall time per closed-loop step (ms), split by stage."""

    sumo_ms: float
    observe_ms: float
    plan_ms: float
    control_ms: float


@dataclass(frozen=True)
class Episode:
    """The outcome of one scene run: its log plus bookkeeping."""

    log: EpisodeLog
    end_reason: str  # 'duration' | 'route_completed' | 'ego_left'
    route_length_m: float
    route_progress_m: float
    timing: StepTiming
    wall_s: float
    proposals: tuple = field(default=(), repr=False)  # per step: (executed (T,7), proposal (T,7)) when kept
    # per step: the ego's next link as (state letter, distance m, stop line (2, 2)), or None
    next_links: tuple = field(default=(), repr=False)


def run_episode(
    scene: Scene,
    planner: Planner,
    vehicle: VehicleParams | None = None,
    ssm_file: str = "",
    keep_plans: bool = False,
    on_step=None,
) -> Episode:
    """Run ``scene`` closed-loop with ``planner``; raises on SUMO or insertion errors."""
    vehicle = vehicle or VehicleParams()
    roadmap = load_roadmap(str(scene.network))
    route = roadmap.route(scene.ego_route)
    wall0 = time.perf_counter()
    t_sumo = t_obs = t_plan = t_ctrl = 0.0
    with SumoSession(scene, ssm_vehicle=ego_mod.EGO_ID if ssm_file else "", ssm_file=ssm_file) as sim:
        import libsumo as ls

        # warm-up: background traffic fills the network
        while sim.time < scene.ego_depart_s - 1e-6:
            sim.step()
        ego_mod.add_ego(scene.ego_route, vehicle, depart_lane=roadmap.lanes[route.lane_ids[0]].index)
        waited = 0.0
        while not ego_mod.ego_present():
            sim.step()
            waited += scene.step_s
            if waited > INSERTION_TIMEOUT_S:
                raise ego_mod.EgoInsertionError(
                    f"scene {scene.scene_id}: the ego could not be inserted within {INSERTION_TIMEOUT_S:.0f} s"
                )
        ego_mod.on_inserted()
        reader = FrameReader()
        frames: list[RawFrame] = []
        # SUMO drives the ego for LEAD_IN_S (the last second is the history) before the handover
        for _ in range(int(round(LEAD_IN_S / scene.step_s))):
            frames.append(reader.read(around=ego_mod.EGO_ID, radius=LOG_RADIUS_M))
            del frames[: -HISTORY_STEPS - 1]
            sim.step()
            if not ego_mod.ego_present():
                raise ego_mod.EgoInsertionError(f"scene {scene.scene_id}: the ego left the network during lead-in")
        planner.initialize(PlannerInit(route=route, roadmap=roadmap, vehicle=vehicle, dt=scene.step_s, seed=scene.seed))
        moved = not planner.sumo_drives_ego
        if moved:
            ego_mod.hand_over()
        n_steps = int(round(scene.duration_s / scene.step_s))
        times, ego_rows, decisions, plans, next_links = [], [], [], [], []
        agent_chunks: list[tuple[int, np.ndarray, RawFrame]] = []  # (step, rows near the ego, frame)
        sumo_collisions = []
        vstate: VehicleState | None = None
        end_reason = "duration"
        progress = 0.0
        for k in range(n_steps):
            # 1-2. observe
            t0 = time.perf_counter()
            if not ego_mod.ego_present():
                end_reason = "ego_left"
                break
            frames.append(reader.read(foes_for=(ego_mod.EGO_ID,), around=ego_mod.EGO_ID, radius=LOG_RADIUS_M))
            del frames[: -HISTORY_STEPS - 1]
            if moved and vstate is None:  # handover: the vehicle model starts from SUMO's state
                e = build_observation(frames, roadmap, ego_mod.EGO_ID, route, vehicle).ego
                vstate = VehicleState(e.time, e.x, e.y, e.theta, e.v, e.a, math.atan(e.kappa * vehicle.wheelbase))
            own = vstate.ego_state(vehicle) if moved else None
            obs = build_observation(frames, roadmap, ego_mod.EGO_ID, route, vehicle, ego_state=own)
            progress = obs.route_progress
            # 3. log (the executed state: the vehicle model's for a moved ego, SUMO's for the expert)
            row = obs.ego.as_row()
            times.append(obs.time)
            ego_rows.append(row)
            lk = obs.links_ahead[0] if obs.links_ahead else None
            next_links.append((lk.state, lk.distance, lk.stop_line) if lk is not None else None)
            cur = frames[-1]
            near = np.nonzero(((cur.x - row[0]) ** 2 + (cur.y - row[1]) ** 2 < LOG_RADIUS_M**2)
                              & (np.asarray(cur.ids, dtype=object) != ego_mod.EGO_ID))[0]
            agent_chunks.append((k, near, cur))
            t1 = time.perf_counter()
            t_obs += t1 - t0
            if progress >= route.arclength[-1] - ROUTE_END_MARGIN_M - vehicle.front_from_rear_axle:
                end_reason = "route_completed"
                break
            # 4. plan
            out = planner.plan(obs)
            decisions.append(out.decision)
            if keep_plans:
                prop = out.decision.proposal.states if out.decision else out.trajectory.states
                plans.append((out.trajectory.states.astype(np.float32), prop.astype(np.float32)))
            t2 = time.perf_counter()
            t_plan += t2 - t1
            # 5-6. control and move
            if moved:
                cmd = track(vstate, out.trajectory, vehicle)
                vstate = step_vehicle(vstate, cmd, scene.step_s, vehicle)
                ego_mod.move_ego(vstate.x, vstate.y, vstate.theta, vehicle, lane_hint=obs.ego_lane_id)
            t3 = time.perf_counter()
            t_ctrl += t3 - t2
            sim.step()
            if moved and ego_mod.ego_present():
                ego_mod.report_ego_speed(vstate.v, vstate.a)
            for collider, victim in ego_mod.ego_collisions():
                other = victim if collider == ego_mod.EGO_ID else collider
                sumo_collisions.append((sim.time, other))
            t_sumo += time.perf_counter() - t3
            if on_step is not None:
                on_step(k, n_steps)
        del ls
    n = max(len(times), 1)
    agents = _agent_table(agent_chunks)
    log = EpisodeLog(
        scene_id=scene.scene_id,
        planner=planner.name,
        seed=scene.seed,
        dt=scene.step_s,
        times=np.asarray(times),
        ego=np.asarray(ego_rows).reshape(-1, 7),
        vehicle=vehicle,
        agents=agents,
        route_centerline=route.centerline,
        decisions=tuple(decisions),
        drivable_area=roadmap.drivable_area,
        sumo_collisions=tuple(sumo_collisions),
    )
    if not moved and len(log.ego) > 2:
        log = _with_finite_difference_controls(log)
    return Episode(
        log=log,
        end_reason=end_reason,
        route_length_m=float(route.arclength[-1]),
        route_progress_m=float(progress),
        timing=StepTiming(1e3 * t_sumo / n, 1e3 * t_obs / n, 1e3 * t_plan / n, 1e3 * t_ctrl / n),
        wall_s=time.perf_counter() - wall0,
        proposals=tuple(plans),
        next_links=tuple(next_links),
    )


def _agent_table(chunks: list[tuple[int, np.ndarray, RawFrame]]) -> AgentTable:
    """Stack the per-step agent rows logged near the ego into one AgentTable."""
    if not chunks:
        return AgentTable.empty()
    cat = np.concatenate
    return AgentTable(
        step=cat([np.full(len(rows), k, dtype=int) for k, rows, _ in chunks]),
        id=cat([np.asarray(f.ids, dtype=object)[rows] for _, rows, f in chunks]),
        kind=cat([np.asarray(f.kinds, dtype=object)[rows] for _, rows, f in chunks]),
        **{c: cat([getattr(f, c)[rows] for _, rows, f in chunks]) for c in ("x", "y", "theta", "length", "width", "v")},
    )


def _with_finite_difference_controls(log: EpisodeLog) -> EpisodeLog:
    """For a SUMO-driven ego: jerk = d(a)/dt of SUMO's acceleration, kappa = d(theta)/ds."""
    from dataclasses import replace

    ego = log.ego.copy()
    ego[1:, 6] = np.diff(ego[:, 4]) / log.dt
    ego[0, 6] = 0.0
    ds = np.hypot(*np.diff(ego[:, :2], axis=0).T)
    dth = np.diff(np.unwrap(ego[:, 2]))
    ego[1:, 5] = np.where(ds > 1e-3, dth / np.maximum(ds, 1e-9), 0.0)
    return replace(log, ego=ego)
