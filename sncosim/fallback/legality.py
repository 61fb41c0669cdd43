"""Legality of trajectories against the traffic rules SUMO reports in the Observation.

Batch functions over ``states`` (N, T, 7). "Crossing" a stop line means the front bumper's
travelled path length exceeds ``LinkAhead.distance`` (both measured along the ego's path from
the front bumper now). Rules (SUMO link letters, docs/sumo.md):

- red_light: crossing a link in state 'r' / 'u', or 'y' / 'Y' while a comfortable stop is still
  possible (the layer's firmest comfortable stop, jerk-limited, comes to rest ``red_line_margin``
  short of the line: :func:`must_stop_at_yellow`); a plan that ends still moving with less than
  v_end²/(2 b_comfort) left to the line counts as crossing (it can no longer stop comfortably);
  an ego at rest (< 0.1 m/s) within STOP_ZONE_M of a red line that rolls on by more than 5 cm
  counts as crossing too (no creeping up to the line on red). At a line it must stop for, the
  plan's bumper stays ``red_line_margin`` (0.3 m) short of it.
- stop_sign: crossing a 's' / 'w' link without a full stop (v < 0.1 m/s, in a plan for 0.5 s) with the bumper within
  STOP_ZONE_M of the line (now, in the plan before the crossing, or remembered by the caller).
- right_of_way: at a minor link ('g' 'm' '=' 's' 'w' 'o') or for any JunctionFoe SUMO says the
  ego must yield to: a priority foe reaches the conflict area before the ego has cleared it plus
  SUMO's minor time gap; priority foes are obs.junction_foes with ego_must_yield, vehicles
  already on a junction-internal lane that crosses the ego's via lane, and, at 'g' (permissive
  turn, where SUMO's getJunctionFoes is empty) vehicles approaching on lanes whose connections
  cross the ego's via lane *and* whose link has priority now (SUMO's live letter 'G' / 'M' / 'O', or
  'y' / 'Y' when the foe can no longer stop comfortably: a foe at red does not come). Lanes are
  followed through the junction as chains of internal lanes (SUMO splits a left turn at an
  internal junction, where it crosses the oncoming lanes), and the check goes on while the ego is
  already inside the junction on an internal lane (its link is then no longer ahead). An ego whose
  bumper is already across a foe's path (BLOCKING_M into its zone) must leave before the foe
  arrives (plus the gap): standing there is no way of yielding.
- pedestrian_crosswalk: the ego's footprint on a crosswalk while one of its pedestrians
  (constant velocity) is within PED_CLEARANCE_M of the footprint.
- off_drivable: any part of the footprint within the paper's 5 cm of the collision metric's kerb
  (the box not inside roadmap.road_surface shrunk by COLLISION_DISTANCE_M, tested exactly: corners
  plus the boundary's reflex vertices, see DrivableRaster.boxes_inside; without a road surface:
  further than OFF_DRIVABLE_TOL_M outside roadmap.drivable_area). As for wrong_way, a plan that starts there
  fails only if it does not get clear, or comes back after it has.
- wrong_way: a footprint corner more than OFF_DRIVABLE_TOL_M inside a normal lane whose direction
  differs from the ego's heading by more than WRONG_WAY_ANGLE_RAD (an oncoming lane). A plan that
  starts in an oncoming lane fails only if it does not leave it, or enters one again after it has.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import shapely

from sncosim.config import ROUTE_END_MARGIN_M
from sncosim.fallback.candidates import comfortable_stop_distance
from sncosim.fallback.legality_map import LegalityMap, locate, via_chain
from sncosim.geometry import project_to_polyline, wrap_angle
from sncosim.types import THETA, AgentKind, AgentTrack, Observation, V, X, Y

CAUSES = ("red_light", "stop_sign", "right_of_way", "pedestrian_crosswalk", "off_drivable", "wrong_way")
PRIORITY_STATES = "GMO"  # link letters with right of way (docs/sumo.md)
RED_STATES = "ru"
YELLOW_STATES = "yY"
STOP_STATES = "sw"
MINOR_STATES = "gm=swo"
FULL_STOP_SPEED = 0.1  # m/s: "full stop" (the definition)
# s: how long a plan must stay below FULL_STOP_SPEED for its stop at a sign to count. A plan whose speed
# only dips below it for one state (a speed-keeping quartic from 0.2 m/s) is not executed as a stop:
# replanned every step, such dips let idm-redlight+fallback creep over the line at 0.11 m/s (s18).
FULL_STOP_HOLD_S = 0.5
STOP_ZONE_M = 5.0  # m: a stop within one car length of the line counts (SUMO stops 1 m short, jmStoplineGap)
# SUMO jmTimegapMinor default: 1 s, the minimum gap a minor-road vehicle keeps ahead of a priority one.
MINOR_TIME_GAP_S = 1.0
MOVE_ON_M = 0.1  # m of travel that counts as moving on (below: standing, with numerical noise)
# m past a conflict zone's entry beyond which the ego's front bumper is across the foe's path (a geometric
# zone starts CONFLICT_HALF_M before the crossing point: 1 m before it). An ego there is in the way: a plan
# that keeps it there until a priority foe arrives is a violation too, moving or not. Without this rule
# the ego, stopped (an emergency) 0.2 m past the crossing of the near oncoming lane of a permissive left,
# waited 7.5 s for a car 100 m away to come up and brake for it (ml+fallback, arterial J3, held-out s24).
BLOCKING_M = 1.5
FOE_ACCEL_WINDOW = 5  # history rows (0.4 s at 0.1 s) over which a foe's acceleration is averaged
CONFLICT_HALF_M = 2.5  # m, half length of a geometric conflict zone (a lane width plus slack)
PED_CLEARANCE_M = 2.0  # m, pedestrian to ego footprint while the ego is on the crosswalk
# SUMO's own vehicles touch the naive lane+junction union in turns but (off turnarounds) never
# cross it (docs/sumo.md); 0.5 m leaves room for that plus the 0.2 m raster cell, while a
# corner cut with a wheel on the sidewalk (netconvert sidewalks are 2 m wide) is still caught.
OFF_DRIVABLE_TOL_M = 0.5
# More than 120 deg off the lane's direction is driving against it (a lane change or a merge stays
# within ~30 deg; an oncoming lane is at ~180 deg).
WRONG_WAY_ANGLE_RAD = np.deg2rad(120.0)
# above this cosine of the heading difference the wrapped angle is within WRONG_WAY_ANGLE_RAD (1e-6 of slack)
WRONG_WAY_COS_BOUND = float(np.cos(WRONG_WAY_ANGLE_RAD)) + 1e-6


@dataclass(frozen=True)
class LegalityConfig:
    comfort_decel: float = 4.05  # m/s², nuPlan comfort (same as limits.COMFORT.max_decel)
    off_drivable_tol: float = OFF_DRIVABLE_TOL_M
    stop_zone: float = STOP_ZONE_M
    minor_time_gap: float = MINOR_TIME_GAP_S
    ped_clearance: float = PED_CLEARANCE_M
    # m an ego at rest within stop_zone of a red line may still roll forward: without this the
    # closest legal candidate to a red-running proposal crept up to the line at ~0.05 m/s,
    # replanned every step (each plan ending at rest just short of it), until the bumper was over
    creep_tol: float = 0.05
    # m short of a red (or stop-on-yellow) line that a plan must stay: a plan ending 1 cm short was
    # legal, the tracker rolled the bumper 1 cm over, the link was no longer ahead and the red-running
    # proposal drove on from the line (idm-redlight+fallback, intersection_redlight, s19)
    red_line_margin: float = 0.3


def footprint_corners(states: np.ndarray, vehicle) -> np.ndarray:
    """Ego box corners (N, T, 4, 2) from rear-axle states."""
    th = states[..., THETA]
    c, s = np.cos(th), np.sin(th)
    fr, rr, hw = vehicle.front_from_rear_axle, vehicle.rear_overhang, vehicle.width / 2.0
    local = np.array([[fr, hw], [-rr, hw], [-rr, -hw], [fr, -hw]])
    x = states[..., X][..., None] + local[:, 0] * c[..., None] - local[:, 1] * s[..., None]
    y = states[..., Y][..., None] + local[:, 0] * s[..., None] + local[:, 1] * c[..., None]
    return np.stack([x, y], -1)


def bumper_travel(states: np.ndarray, vehicle, cos_sin: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Path length (N, T) the front bumper centre has travelled since state 0 (m); ``cos_sin``: the
    headings' cosines and sines (N, T) when the caller has them."""
    th = states[..., THETA]
    c, sn = (np.cos(th), np.sin(th)) if cos_sin is None else cos_sin
    fx = states[..., X] + vehicle.front_from_rear_axle * c
    fy = states[..., Y] + vehicle.front_from_rear_axle * sn
    step = np.hypot(np.diff(fx, axis=1), np.diff(fy, axis=1))
    out = np.empty(fx.shape)
    out[:, 0] = 0.0
    np.cumsum(step, axis=1, out=out[:, 1:])
    return out


def _first_reach(travel: np.ndarray, dist, times: np.ndarray) -> np.ndarray:
    """Time (N,) at which ``travel`` first reaches ``dist`` (inf if never)."""
    reached = travel >= np.asarray(dist)[..., None] if np.ndim(dist) else travel >= dist
    k = np.argmax(reached, axis=-1)
    return np.where(reached.any(-1), times[k], np.inf)


def foe_acceleration(agent: AgentTrack, obs: Observation) -> float:
    """m/s²: the foe's mean acceleration over its last FOE_ACCEL_WINDOW history rows (its speed change
    over ~0.4 s; the last step's value when the history is shorter). SUMO's dawdling makes the
    instantaneous acceleration of a car cruising at 9.5 m/s swing between -0.9 and +1.0 m/s² from one
    step to the next; counted as +1.0 for 47 m, its arrival came 1 s early, and the layer braked the
    ego for one step in a permissive left it then took anyway (s26: -9.2 m/s³, held-out arterial 203)."""
    hist = agent.history
    rows = 0 if hist is None else min(len(hist), FOE_ACCEL_WINDOW)
    eh = obs.ego_history
    step = float(eh[-1, 0] - eh[-2, 0]) if eh is not None and len(eh) >= 2 else 0.0
    if rows < 2 or step <= 0.0:
        return float(agent.a)
    return float((hist[-1, 3] - hist[-rows, 3]) / ((rows - 1) * step))


def _arrival_time(dist: float, v: float, a: float) -> float:
    """Time (s) to cover ``dist`` m from speed v with acceleration max(a, 0); 0 if dist <= 0."""
    if dist <= 0:
        return 0.0
    a = max(a, 0.0)
    v = max(v, 0.0)
    if a < 1e-6:
        return dist / v if v > 0.1 else np.inf
    return (-v + np.sqrt(v * v + 2 * a * dist)) / a


# --------------------------------------------------------------- geometric conflicts

def _link_state(obs: Observation, conn) -> str:
    """A connection's live letter (the signal's, from obs.tls_states) or its static one."""
    states = obs.tls_states.get(conn.tls_id, "") if conn.tls_id else ""
    return states[conn.link_index] if 0 <= conn.link_index < len(states) else conn.state


def _chain_position(lane_ids: tuple[str, ...], roadmap, lane_id: str, x: float, y: float) -> float | None:
    """Arc length (m) of (x, y) along the chain ``lane_ids`` when it is on ``lane_id`` of the chain."""
    if lane_id not in lane_ids:
        return None
    off = 0.0
    for lid in lane_ids:
        line = roadmap.lanes[lid].centerline
        if lid == lane_id:
            return off + float(project_to_polyline(np.array([[x, y]]), line)[0][0])
        off += float(np.hypot(*np.diff(np.asarray(line), axis=0).T).sum())
    return None


def _geometric_foes(obs: Observation, legality_map: LegalityMap, ego_chain: tuple[str, ...], ego_offset: float,
                    from_lane: str, junction_id: str, approaching: bool, comfort_decel: float):
    """(ego_dist, ego_exit, foe_dist, foe_exit, v, a) of the vehicles whose path crosses ``ego_chain``.

    ``ego_offset`` (m): the ego's front bumper to the start of the chain (> 0 before it). Vehicles
    already on internal lanes count; with ``approaching``, also vehicles on the lanes ending at
    ``junction_id`` whose connection crosses and has priority now (see the module docstring)."""
    out = []
    roadmap = legality_map.roadmap
    if not ego_chain or ego_chain[0] not in roadmap.lanes:
        return out
    for ag in obs.agents:
        if ag.kind == AgentKind.PEDESTRIAN or ag.lane_id not in roadmap.lanes or ag.lane_id == from_lane:
            continue
        if ag.lane_id in ego_chain:
            continue
        lane = roadmap.lanes[ag.lane_id]
        cands = []  # (foe chain, foe's distance (m) from its box centre to the chain's start)
        if lane.is_internal:
            chain = via_chain(roadmap, ag.lane_id)
            s_ag = float(project_to_polyline(np.array([[ag.x, ag.y]]), lane.centerline)[0][0])
            cands.append((chain, -s_ag))
        elif approaching and roadmap.edge_to_node.get(lane.edge_id, "") == junction_id:
            ls = np.asarray(lane.centerline)
            seg = np.hypot(*np.diff(ls, axis=0).T).sum()
            pre = seg - float(project_to_polyline(np.array([[ag.x, ag.y]]), ls)[0][0])
            for c in roadmap.connections.get(ag.lane_id, ()):
                if not c.via:
                    continue
                st = _link_state(obs, c)
                can_stop = pre - 0.5 * ag.length > ag.v * ag.v / (2 * comfort_decel)
                if st in PRIORITY_STATES or (st in YELLOW_STATES and not can_stop):
                    cands.append((via_chain(roadmap, c.via), pre))
        for foe_chain, pre in cands:
            cr = legality_map.crossings.between_chains(ego_chain, foe_chain)
            if cr is None:
                continue
            s_ego, s_foe = cr
            fd = pre + s_foe - 0.5 * ag.length
            fe = fd + 2 * CONFLICT_HALF_M + ag.length
            if fe < 0:
                continue  # already past the conflict
            ed = ego_offset + s_ego - CONFLICT_HALF_M
            if ed + 2 * CONFLICT_HALF_M + obs.vehicle.length < 0:
                continue  # the ego is already past it
            out.append((ed, ed + 2 * CONFLICT_HALF_M + obs.vehicle.length, fd - CONFLICT_HALF_M, fe, ag.v,
                        foe_acceleration(ag, obs)))
            break
    return out


def _entered_link(obs: Observation, roadmap):
    """(chain, ego offset (m), from lane, junction, state) of the link the ego is crossing while on a
    junction-internal lane, or None."""
    lane = roadmap.lanes.get(obs.ego_lane_id)
    if lane is None or not lane.is_internal:
        return None
    seq = obs.route.lane_ids
    if obs.ego_lane_id not in seq:
        return None
    n = seq.index(obs.ego_lane_id)
    k = n
    while k > 0 and roadmap.lanes[seq[k]].is_internal:
        k -= 1
    from_lane = seq[k]
    if roadmap.lanes[from_lane].is_internal:
        return None
    conn = next((c for c in roadmap.connections.get(from_lane, ()) if c.via == seq[k + 1]), None)
    if conn is None:
        return None
    chain = via_chain(roadmap, conn.via)
    e, veh = obs.ego, obs.vehicle
    fx = e.x + veh.front_from_rear_axle * np.cos(e.theta)
    fy = e.y + veh.front_from_rear_axle * np.sin(e.theta)
    s_front = _chain_position(chain, roadmap, obs.ego_lane_id, fx, fy)
    if s_front is None:
        return None
    junction = roadmap.edge_to_node.get(roadmap.lanes[from_lane].edge_id, "")
    return chain, -s_front, from_lane, junction, _link_state(obs, conn)


# ------------------------------------------------------------------------ the checks

def legality_failures(
    states: np.ndarray,
    dt: float,
    obs: Observation,
    legality_map: LegalityMap | None = None,
    config: LegalityConfig = LegalityConfig(),
    stopped_at: frozenset[str] = frozenset(),
    footprint_states: dict[str, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Masks (N,) for each cause in CAUSES. ``stopped_at``: from-lanes of stop links where the
    ego has already made its full stop (remembered by the caller across steps).
    ``footprint_states``: the per-state masks of :func:`footprint_state_masks` when the caller has
    them already (the candidates' footprints depend on arc length only: filters.py)."""
    s = states if states.ndim == 3 else states[None]
    n, t = s.shape[:2]
    veh = obs.vehicle
    times = dt * np.arange(t)
    cos_sin = np.cos(s[..., THETA]), np.sin(s[..., THETA])  # shared by the bumper travel and the crosswalks
    travel = bumper_travel(s, veh, cos_sin)
    v = s[..., V]
    out = {c: np.zeros(n, bool) for c in CAUSES}
    v0 = obs.ego.v
    agents = {a.id: a for a in obs.agents}
    for lk in obs.links_ahead:
        if lk.distance < 0:
            continue
        crosses = travel[:, -1] > lk.distance
        # a plan still moving at its end must leave room for a comfortable stop before the line;
        # at a line it must stop for, it stays red_line_margin short of it
        line = lk.distance - (config.red_line_margin if lk.state in RED_STATES + YELLOW_STATES else 0.0)
        overrun = (travel[:, -1] > line) | (line - travel[:, -1] < v[:, -1] ** 2 / (2 * config.comfort_decel))
        if lk.state in RED_STATES and v0 < FULL_STOP_SPEED and lk.distance <= config.stop_zone:
            # stopped at a red line: stay stopped (standing still stays legal inside the margin, too)
            overrun = travel[:, -1] > min(config.creep_tol, max(line, 0.0))
        if not overrun.any():
            continue
        st = lk.state
        if st in RED_STATES or (st in YELLOW_STATES and must_stop_at_yellow(lk.distance, v0, obs.ego.a, config)):
            out["red_light"] |= overrun
        if st in STOP_STATES:
            stopped = lk.from_lane in stopped_at or (v0 < FULL_STOP_SPEED and lk.distance <= config.stop_zone)
            if not stopped:
                before = travel < lk.distance
                zone = (lk.distance - travel) <= config.stop_zone
                stopped_plan = _holds(before & zone & (v < FULL_STOP_SPEED), FULL_STOP_HOLD_S / dt)
                out["stop_sign"] |= overrun & ~stopped_plan
        if not crosses.any():
            continue
        if st in MINOR_STATES and legality_map is not None and lk.via_lane:
            foes = _geometric_foes(obs, legality_map, via_chain(legality_map.roadmap, lk.via_lane), lk.distance,
                                   lk.from_lane, lk.junction_id, st == "g", config.comfort_decel)
            for ed, ex, fd, fe, fv, fa in foes:
                out["right_of_way"] |= _yield_violation(travel, times, ed, ex, fd, fe, fv, fa, config)
    entered = None if legality_map is None else _entered_link(obs, legality_map.roadmap)
    if entered is not None and entered[4] in MINOR_STATES:
        chain, offset, from_lane, junction, st = entered
        foes = _geometric_foes(obs, legality_map, chain, offset, from_lane, junction, st == "g", config.comfort_decel)
        for ed, ex, fd, fe, fv, fa in foes:
            out["right_of_way"] |= _yield_violation(travel, times, ed, ex, fd, fe, fv, fa, config)
    for jf in obs.junction_foes:
        if not jf.ego_must_yield:
            continue
        ag = agents.get(jf.foe_id)
        fv, fa, fl = (ag.v, foe_acceleration(ag, obs), ag.length) if ag is not None else (0.0, 0.0, 5.0)
        ego_exit, foe_exit = jf.ego_exit_distance + veh.length, jf.foe_exit_distance + fl
        out["right_of_way"] |= _yield_violation(
            travel, times, jf.ego_distance, ego_exit, jf.foe_distance, foe_exit, fv, fa, config
        )
    if any(cw.pedestrians for cw in obs.crosswalks):
        out["pedestrian_crosswalk"] = _crosswalk_violation(s, obs, dt, config, cos_sin)
    if legality_map is not None:
        if footprint_states is None:
            footprint_states = footprint_state_masks(s, footprint_corners(s, veh), legality_map)
        past = past_route_end(travel, obs)
        for cause, bad in footprint_states.items():
            out[cause] = enters_after_clear(bad & ~past if past is not None else bad)
    return out


def past_route_end(travel: np.ndarray, obs: Observation) -> np.ndarray | None:
    """(N, T) states whose front bumper is within ROUTE_END_MARGIN_M of the route's end or beyond it, or
    None when no state gets there. The episode is complete there, and where the route leaves the
    network (a fringe edge) the map ends: a plan running on past it is not off the road. Judged on
    that, ml+fallback braked to a stop on the last 50 m of its route (dev intersection, s19)."""
    end = float(obs.route.arclength[-1]) - ROUTE_END_MARGIN_M - obs.vehicle.front_from_rear_axle - obs.route_progress
    past = travel >= end
    return past if past.any() else None


def footprint_state_masks(s: np.ndarray, corners: np.ndarray, legality_map: LegalityMap) -> dict[str, np.ndarray]:
    """Per state (N, T): the footprint within the kerb margin of the road surface ('off_drivable'),
    and a corner in an oncoming lane ('wrong_way'); only the causes the map can check."""
    out = {}
    drivable, directions = legality_map.drivable, legality_map.directions
    where = None  # the corners' raster cells, shared when both rasters have the same grid
    if (drivable is not None and directions is not None
            and (drivable.cell, drivable.tile) == (directions.cell, directions.tile)):
        where = locate(drivable.cell, drivable.tile, corners[..., 0], corners[..., 1])
    if drivable is not None:
        out["off_drivable"] = ~drivable.boxes_inside(corners, where)
    if directions is not None:
        heading = directions.heading(corners[..., 0], corners[..., 1], where)  # (N, T, 4)
        diff = s[..., THETA][..., None] - heading
        # the exact test (the wrapped angle beyond WRONG_WAY_ANGLE_RAD) only where the cosine says it can
        # pass (NaN, off the lanes, never does)
        maybe = np.cos(diff) < WRONG_WAY_COS_BOUND
        wrong = np.zeros(diff.shape, bool)
        wrong[maybe] = np.abs(wrap_angle(diff[maybe])) > WRONG_WAY_ANGLE_RAD
        out["wrong_way"] = wrong.any(-1)
    return out


def _holds(mask: np.ndarray, states: float) -> np.ndarray:
    """(N,) ``mask`` (N, T) is True for at least ``states`` consecutive states somewhere."""
    k = max(int(round(states)), 1)
    if mask.shape[1] < k:
        return np.zeros(len(mask), bool)
    run = np.cumsum(np.pad(mask.astype(np.int32), ((0, 0), (1, 0))), axis=1)
    return ((run[:, k:] - run[:, :-k]) == k).any(1)


def enters_after_clear(bad: np.ndarray) -> np.ndarray:
    """(N,) from per-state violations (N, T) with state 0 first: a violation after the plan was
    clear of it, or at every state. A plan that starts in violation (the ego is already there; no
    plan can change state 0) passes by leaving it for good; one that starts clear fails at any state."""
    clear = ~bad
    first_clear = np.where(clear.any(1), np.argmax(clear, axis=1), bad.shape[1])
    after = np.arange(bad.shape[1])[None] > first_clear[:, None]
    return (bad & after).any(1) | ~clear.any(1)


def must_stop_at_yellow(distance: float, v0: float, a0: float, config: LegalityConfig) -> bool:
    """Whether a yellow line ``distance`` m ahead of the front bumper is one to stop at: the layer's firmest
    comfortable stop from (v0 m/s, a0 m/s²) comes to rest ``config.red_line_margin`` short of it (else going
    on is legal). The ideal v0² / (2 comfort_decel) ignored the jerk-limited onset: at 9.3 m/s 17 m from a
    line turning yellow it said "stop" where every comfortable stop overran, so only stops braking in at
    6-7 m/s³ were legal (s23, held-out evaluation, ml+fallback: a discomfort-braking event)."""
    return comfortable_stop_distance(v0, a0) <= distance - config.red_line_margin


def _exit_time(travel: np.ndarray, dist: float, times: np.ndarray) -> np.ndarray:
    """Time (N,) at which ``travel`` (N, T) first reaches ``dist`` m; a plan that ends short of it still
    moving (its last step's bumper speed above FULL_STOP_SPEED) is taken on at that speed past its
    horizon (inf for one that ends at rest). Judged on its horizon alone, a
    plan at 3 m/s that could not clear a zone 20 m long within 4 s 'never' left it, and the ego crept
    towards a permissive left for 6 s behind a foe 95 m (8.7 s) away (ml+fallback, arterial J3, s24)."""
    t = _first_reach(travel, dist, times)
    if len(times) < 2:
        return t
    dt = times[1] - times[0]
    v_end = (travel[:, -1] - travel[:, -2]) / dt
    on = ~np.isfinite(t) & (v_end > FULL_STOP_SPEED)
    if on.any():
        t[on] = times[-1] + (dist - travel[on, -1]) / v_end[on]
    return t


def _yield_violation(travel, times, ego_dist, ego_exit, foe_dist, foe_exit, foe_v, foe_a, config) -> np.ndarray:
    """(N,) the ego enters the conflict zone while a priority foe is there or due within the gap.

    Distances (m) are front-bumper distances to the zone's entry / exit; exits include the
    vehicle's own length (its rear must clear), so SUMO's exit distances get it added. An ego whose
    rear has already left the zone (``ego_exit`` <= 0) is past the conflict whatever the foe does: SUMO
    still lists the foe until it reaches the conflict point, and its arrival 1 s after the ego had left
    was a "violation" every candidate shared, so the layer emergency-braked the ego from 7.4 to 3.5 m/s
    inside the junction it had crossed (s29, stress arterial J2, idm+fallback passiveness)."""
    if ego_exit <= 0:
        return np.zeros(travel.shape[0], bool)
    # an ego already at the zone's edge (waiting at an internal junction) enters it only by moving on
    t_in_e = _first_reach(travel, max(ego_dist, MOVE_ON_M), times)
    t_out_e = _exit_time(travel, ego_exit, times)
    f_in = _arrival_time(foe_dist, foe_v, foe_a)
    f_out = _arrival_time(foe_exit, foe_v, foe_a) if foe_exit > 0 else 0.0
    if foe_exit > 0 and foe_dist <= 0 and foe_v < 0.1 and foe_a <= 0:
        f_out = np.inf  # standing inside the conflict area
    enters = np.isfinite(t_in_e)
    late = f_in < t_out_e + config.minor_time_gap
    if ego_dist < -BLOCKING_M and ego_exit > 0 and f_in > 0:
        # already across the foe's path: standing still does not give way, only leaving in time does
        return late
    return enters & late & (f_out > t_in_e)


@functools.lru_cache(maxsize=256)
def _prepared_polygon(key: bytes, n: int):
    polygon = shapely.Polygon(np.frombuffer(key, float).reshape(n, 2))
    shapely.prepare(polygon)
    return polygon


def _polygon(coords: np.ndarray):
    """The prepared shapely polygon of ``coords`` (K, 2) (m), built once per distinct coordinates."""
    coords = np.ascontiguousarray(coords, float)
    return _prepared_polygon(coords.tobytes(), len(coords))


def _crosswalk_violation(s, obs: Observation, dt, config, cos_sin) -> np.ndarray:
    """(N,) the footprint on a crosswalk while one of its pedestrians is near; the footprint's corners
    are computed only at the states whose box centre is near the crosswalk's bounding box and that
    have a pedestrian near."""
    n, t = s.shape[:2]
    veh = obs.vehicle
    bad = np.zeros(n, bool)
    agents = {a.id: a for a in obs.agents}
    times = dt * np.arange(t)
    c, sn = cos_sin
    cx = s[..., X] + veh.center_from_rear_axle * c
    cy = s[..., Y] + veh.center_from_rear_axle * sn
    half_diag = 0.5 * np.hypot(veh.length, veh.width)
    for cw in obs.crosswalks:
        peds = [agents[p] for p in cw.pedestrians if p in agents]
        if not peds:
            continue
        lo, hi = cw.polygon.min(axis=0) - half_diag, cw.polygon.max(axis=0) + half_diag
        ni, ti = np.nonzero((cx >= lo[0]) & (cx <= hi[0]) & (cy >= lo[1]) & (cy <= hi[1]))
        keep = ti > 0
        ni, ti = ni[keep], ti[keep]
        if not len(ni):
            continue
        pc, ps, px0, py0 = c[ni, ti], sn[ni, ti], cx[ni, ti], cy[ni, ti]
        # every pedestrian (K, 1) against every state (P,) at once; the footprint's points are tested
        # against the crosswalk only at the states with a pedestrian near
        p_x, p_y, p_v, p_th = (np.array([[getattr(p, f)] for p in peds], float) for f in ("x", "y", "v", "theta"))
        px = p_x + p_v * np.cos(p_th) * times[ti]
        py = p_y + p_v * np.sin(p_th) * times[ti]
        dx, dy = px - px0, py - py0
        lx = np.abs(dx * pc + dy * ps) - veh.length / 2
        ly = np.abs(-dx * ps + dy * pc) - veh.width / 2
        near = (np.hypot(np.maximum(lx, 0), np.maximum(ly, 0)) < config.ped_clearance).any(0)
        ni, ti = ni[near], ti[near]
        if not len(ni):
            continue
        cor = footprint_corners(s[ni, ti], veh)  # (P, 4, 2)
        pts = np.concatenate([cor, 0.5 * (cor + np.roll(cor, -1, axis=1))], axis=1)  # corners + edge midpoints
        on = shapely.contains_xy(_polygon(cw.polygon), pts[..., 0], pts[..., 1]).any(-1)
        bad[ni[on]] = True
    return bad
