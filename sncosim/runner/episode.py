"""One scene in SUMO: a start, then a short step repeated, written down by a recorder.

  start_episode   warm-up (background traffic alone), ego insertion, lead-in (SUMO drives the ego;
                  its last second becomes the history the planner sees)
  hand_over       the vehicle model takes the ego over from SUMO's state
  _step           1 observe, 2 plan, 3 track, 4 move the ego, let the adversaries act, step SUMO, 5 record
  EpisodeRecorder builds the EpisodeLog and the Episode
  run_episode     a planner's closed loop; run_expert: SUMO drives the ego all along (the log)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from sncosim.config import MAX_WARMUP_S, ROUTE_END_MARGIN_M
from sncosim.control import VehicleState, step_vehicle, track
from sncosim.planners.base import Planner, PlannerInit, PlannerOutput
from sncosim.planners.expert import EXPERT_NAME
from sncosim.roadmap import RoadMap, route_lane_lines
from sncosim.scenario import Scene
from sncosim.sumo import ego as ego_mod
from sncosim.sumo.adversaries import AdversaryController
from sncosim.sumo.network import load_roadmap
from sncosim.sumo.observe import AGENT_RADIUS_M, FrameWindow, RawFrame, build_observation, observed_ego_state
from sncosim.sumo.session import SumoConfig, SumoSession
from sncosim.types import AgentTable, Decision, EpisodeLog, Observation, Route, VehicleParams

INSERTION_TIMEOUT_S = 60.0  # s the ego may wait for a free insertion spot (simulated time)
LOG_RADIUS_M = 60.0  # agents logged within this distance of the ego
# SUMO drives the freshly inserted ego this long before the planner takes over: insertion can
# place it right behind a leader (2.3 m at 14 m/s seen on the arterial); 3 s lets SUMO's driver
# open the gap, and the last second becomes the history the planner sees.
LEAD_IN_S = 3.0


class NonFinitePlanError(RuntimeError):
    """A planner without the fallback returned NaN or inf: the scene ends as an error row."""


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


def sumo_config(scene: Scene, ssm_file: str = "") -> SumoConfig:
    """The SUMO run of ``scene``; with ``ssm_file``, SUMO's SSM device watches the ego."""
    return SumoConfig(
        network=scene.network, route_files=scene.route_files, additional_files=scene.additional_files,
        seed=scene.seed, step_s=scene.step_s, begin_s=scene.begin_s, label=scene.scene_id,
        ssm_vehicle=ego_mod.EGO_ID if ssm_file else "", ssm_file=ssm_file,
    )


# ------------------------------------------------------------------------------------ start


def start_episode(sim: SumoSession, scene: Scene, roadmap: RoadMap, route: Route,
                  adversaries: AdversaryController | None = None) -> FrameWindow:
    """Warm-up, ego insertion and lead-in (the adversaries act from the ego's insertion on); returns
    the frames read during the lead-in (the ego's history). Raises EgoInsertionError when the ego
    cannot be put on or kept on the road."""
    if not (math.isfinite(scene.warmup_s) and 0.0 <= scene.warmup_s <= MAX_WARMUP_S):  # scenes built in code
        raise ValueError(f"scene {scene.scene_id}: warmup_s must be in [0, {MAX_WARMUP_S:g}] s, got {scene.warmup_s}")
    max_steps = math.ceil(MAX_WARMUP_S / scene.step_s) + 1  # a simulated-time limit, whatever the clock does
    for _ in range(max_steps):  # warm-up: background traffic fills the network
        if sim.time >= scene.ego_depart_s - 1e-6:
            break
        sim.step()
    else:
        raise ego_mod.EgoInsertionError(f"scene {scene.scene_id}: the warm-up did not end within {MAX_WARMUP_S:g} s "
                                        "of simulated time")
    ego_mod.add_ego(scene.ego_route, depart_lane=roadmap.lanes[route.lane_ids[0]].index)
    waited = 0.0
    while not ego_mod.ego_present():
        sim.step()
        waited += scene.step_s
        if waited > INSERTION_TIMEOUT_S:
            raise ego_mod.EgoInsertionError(
                f"scene {scene.scene_id}: the ego could not be inserted within {INSERTION_TIMEOUT_S:.0f} s"
            )
    ego_mod.on_inserted()
    window = FrameWindow(ego_mod.EGO_ID, AGENT_RADIUS_M)  # the planner sees further than the trace logs
    for _ in range(int(round(LEAD_IN_S / scene.step_s))):  # SUMO drives the ego
        window.read(with_foes=False)
        if adversaries is not None:
            adversaries.step()
        sim.step()
        if not ego_mod.ego_present():
            raise ego_mod.EgoInsertionError(f"scene {scene.scene_id}: the ego left the network during lead-in")
    return window


def hand_over(window: FrameWindow, vehicle: VehicleParams) -> VehicleState:
    """From now on the harness moves the ego: reads the first closed-loop frame and starts the
    vehicle model from SUMO's state of the ego in it."""
    ego_mod.hand_over()
    window.read()
    e = observed_ego_state(window.frames, ego_mod.EGO_ID, vehicle)
    return VehicleState(e.time, e.x, e.y, e.theta, e.v, e.a, math.atan(e.kappa * vehicle.wheelbase))


# ------------------------------------------------------------------------------------ record


class EpisodeRecorder:
    """Collects one episode step by step and builds its EpisodeLog / Episode at the end."""

    def __init__(self, scene: Scene, planner: str, vehicle: VehicleParams, roadmap: RoadMap, route: Route,
                 keep_plans: bool = False) -> None:
        self.scene, self.planner, self.vehicle, self.roadmap, self.route = scene, planner, vehicle, roadmap, route
        self.keep_plans = keep_plans
        self.adversaries = AdversaryController(scene.adversaries, roadmap, scene.seed)
        self.times: list[float] = []
        self.ego_rows: list[np.ndarray] = []
        self.next_links: list = []
        self.agent_chunks: list[tuple[int, np.ndarray, RawFrame]] = []  # (step, rows near the ego, frame)
        self.decisions: list[Decision | None] = []
        self.plans: list[tuple[np.ndarray, np.ndarray]] = []
        self.sumo_collisions: list[tuple[float, str]] = []
        self.progress = 0.0  # m along the route at the last observation
        self.end_reason = "duration"

    def observation(self, k: int, obs: Observation, frame: RawFrame) -> None:
        """Step ``k``'s executed ego state, its next link and the agents near it in ``frame``."""
        row = obs.ego.as_row()
        self.progress = obs.route_progress
        self.times.append(obs.time)
        self.ego_rows.append(row)
        lk = obs.links_ahead[0] if obs.links_ahead else None
        self.next_links.append((lk.state, lk.distance, lk.stop_line) if lk is not None else None)
        near = np.nonzero(((frame.x - row[0]) ** 2 + (frame.y - row[1]) ** 2 < LOG_RADIUS_M**2)
                          & (np.asarray(frame.ids, dtype=object) != ego_mod.EGO_ID))[0]
        self.agent_chunks.append((k, near, frame))

    def route_completed(self) -> bool:
        """True (and the episode ends) once the ego's front bumper is at the route's end."""
        done = self.progress >= self.route.arclength[-1] - ROUTE_END_MARGIN_M - self.vehicle.front_from_rear_axle
        if done:
            self.end_reason = "route_completed"
        return done

    def plan(self, out: PlannerOutput) -> None:
        self.decisions.append(out.decision)
        if self.keep_plans:
            prop = out.decision.proposal.states if out.decision else out.trajectory.states
            self.plans.append((out.trajectory.states.astype(np.float32), prop.astype(np.float32)))

    def sumo_step(self, t: float) -> None:
        """After a SUMO step at time ``t`` (s): the collisions SUMO reported for the ego."""
        for collider, victim in ego_mod.ego_collisions():
            self.sumo_collisions.append((t, victim if collider == ego_mod.EGO_ID else collider))

    def episode(self, timing: StepTiming, wall_s: float, sumo_drove: bool = False) -> Episode:
        """The Episode; ``sumo_drove``: jerk and curvature of the log by finite differences."""
        s = self.scene
        log = EpisodeLog(
            scene_id=s.scene_id, planner=self.planner, seed=s.seed, dt=s.step_s, times=np.asarray(self.times),
            ego=np.asarray(self.ego_rows).reshape(-1, 7), vehicle=self.vehicle, agents=_agent_table(self.agent_chunks),
            route_centerline=self.route.centerline, decisions=tuple(self.decisions),
            drivable_area=self.roadmap.road_surface if self.roadmap.road_surface is not None else
            self.roadmap.drivable_area, sumo_collisions=tuple(self.sumo_collisions),
            route_lanes=route_lane_lines(self.roadmap, self.route), adversary_events=tuple(self.adversaries.events),
        )
        if sumo_drove and len(log.ego) > 2:
            log = _with_finite_difference_controls(log)
        return Episode(
            log=log, end_reason=self.end_reason, route_length_m=float(self.route.arclength[-1]),
            route_progress_m=float(self.progress), timing=timing, wall_s=wall_s, proposals=tuple(self.plans),
            next_links=tuple(self.next_links),
        )


class _Clock:
    """Wall time per stage of the step (s), summed over the episode."""

    def __init__(self) -> None:
        self.sumo = self.observe = self.plan = self.control = 0.0
        self._t = time.perf_counter()

    def lap(self) -> float:
        now = time.perf_counter()
        dt, self._t = now - self._t, now
        return dt

    def timing(self, steps: int) -> StepTiming:
        n = max(steps, 1)
        return StepTiming(1e3 * self.sumo / n, 1e3 * self.observe / n, 1e3 * self.plan / n, 1e3 * self.control / n)


# ------------------------------------------------------------------------------------ step


def _step(
    k: int, sim: SumoSession, window: FrameWindow, planner: Planner, vstate: VehicleState, scene: Scene,
    recorder: EpisodeRecorder, clock: _Clock,
) -> VehicleState | None:
    """One closed-loop step from the latest frame; the vehicle state after it, None once the route
    is completed (the next frame is read by the caller: none after the last step)."""
    vehicle = recorder.vehicle
    # 1. observe (the ego's own state is the vehicle model's)
    obs = build_observation(window.frames, recorder.roadmap, ego_mod.EGO_ID, recorder.route, vehicle,
                            ego_state=vstate.ego_state(vehicle))
    recorder.observation(k, obs, window.latest)
    clock.observe += clock.lap()
    if recorder.route_completed():
        return None
    # 2. plan (the fallback, if any, runs inside the planner wrapper)
    out = planner.plan(obs)
    if not np.isfinite(out.trajectory.states).all():  # never hand NaN or inf to the controller and SUMO
        raise NonFinitePlanError(f"planner {planner.name} returned a non-finite trajectory at step {k} "
                                 f"(t = {obs.time:.1f} s); a '+fallback' planner replaces such a proposal")
    recorder.plan(out)
    clock.plan += clock.lap()
    # 3. track the plan with the vehicle model
    vstate = step_vehicle(vstate, track(vstate, out.trajectory, vehicle, scene.step_s), scene.step_s, vehicle)
    # 4. move the ego, let the adversaries act and step SUMO
    ego_mod.move_ego(vstate.x, vstate.y, vstate.theta, vehicle, lane_hint=obs.ego_lane_id)
    clock.control += clock.lap()
    recorder.adversaries.step()
    sim.step()
    if ego_mod.ego_present():
        ego_mod.report_ego_speed(vstate.v, vstate.a)
    # 5. record what SUMO saw
    recorder.sumo_step(sim.time)
    clock.sumo += clock.lap()
    return vstate


def _next_frame(window: FrameWindow, recorder: EpisodeRecorder) -> bool:
    """Read the next step's frame; False (the episode ends) when the ego has left the network."""
    if not ego_mod.ego_present():
        recorder.end_reason = "ego_left"
        return False
    window.read()
    return True


# ------------------------------------------------------------------------------------ rollouts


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
    recorder = EpisodeRecorder(scene, planner.name, vehicle, roadmap, route, keep_plans)
    with SumoSession(sumo_config(scene, ssm_file)) as sim:
        window = start_episode(sim, scene, roadmap, route, recorder.adversaries)
        planner.initialize(PlannerInit(route=route, roadmap=roadmap, vehicle=vehicle, dt=scene.step_s, seed=scene.seed))
        vstate = hand_over(window, vehicle)
        n_steps = int(round(scene.duration_s / scene.step_s))
        clock = _Clock()
        for k in range(n_steps):
            vstate = _step(k, sim, window, planner, vstate, scene, recorder, clock)
            if vstate is None:
                break
            if on_step is not None:
                on_step(k, n_steps)
            if k + 1 < n_steps and not _next_frame(window, recorder):
                break
    return recorder.episode(clock.timing(len(recorder.times)), time.perf_counter() - wall0)


def run_expert(scene: Scene, vehicle: VehicleParams | None = None, ssm_file: str = "") -> Episode:
    """The logged (expert) ego of ``scene``: SUMO drives it all along, the same start and clock as
    a closed loop (the reference for passiveness and displacement, and the demonstrations)."""
    vehicle = vehicle or VehicleParams()
    roadmap = load_roadmap(str(scene.network))
    route = roadmap.route(scene.ego_route)
    wall0 = time.perf_counter()
    recorder = EpisodeRecorder(scene, EXPERT_NAME, vehicle, roadmap, route)
    clock = _Clock()
    with SumoSession(sumo_config(scene, ssm_file)) as sim:
        window = start_episode(sim, scene, roadmap, route, recorder.adversaries)
        for k in range(int(round(scene.duration_s / scene.step_s))):
            if not _next_frame(window, recorder):
                break
            obs = build_observation(window.frames, roadmap, ego_mod.EGO_ID, route, vehicle)
            recorder.observation(k, obs, window.latest)
            clock.observe += clock.lap()
            if recorder.route_completed():
                break
            recorder.adversaries.step()
            sim.step()
            recorder.sumo_step(sim.time)
            clock.sumo += clock.lap()
    return recorder.episode(clock.timing(len(recorder.times)), time.perf_counter() - wall0, sumo_drove=True)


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
    ego = log.ego.copy()
    ego[1:, 6] = np.diff(ego[:, 4]) / log.dt
    ego[0, 6] = 0.0
    ds = np.hypot(*np.diff(ego[:, :2], axis=0).T)
    dth = np.diff(np.unwrap(ego[:, 2]))
    ego[1:, 5] = np.where(ds > 1e-3, dth / np.maximum(ds, 1e-9), 0.0)
    return replace(log, ego=ego)

