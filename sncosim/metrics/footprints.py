"""The geometry the events measure on an episode log: ego and agent boxes, box distances, the
kerb clearance, in-path encounters (TTC, time headway) and the projection onto the route.

Pure functions over :class:`sncosim.types.EpisodeLog`, vectorised over steps with shapely /
numpy. Conventions: ego pose = rear-axle centre, agent pose = box centre, theta CCW from +x, SI
units. The events that use them and the paper's thresholds are in :mod:`sncosim.metrics.events`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from sncosim.geometry import (
    box_corners,
    interpolate_polyline,
    polyline_arclength,
    project_to_polyline,
    rear_axle_to_center,
    wrap_angle,
)
from sncosim.types import THETA, AgentKind, EpisodeLog, V, X, Y

# SUMO's SSM device as this harness runs it (sncosim/sumo/session.py: --device.ssm.range 60):
SSM_RANGE_M = 60.0  # m: foes farther than this from the ego are not encounters
# Choices of this harness, not the paper's (documented where used):
HEADWAY_MIN_SPEED_MPS = 0.5  # m/s; below it the time headway gap / v_ego is undefined (inf)
LEADER_LATERAL_MARGIN_M = 0.2  # m of lateral slack for "in the ego's path" (see agent_encounters())
# a follower / oncoming agent heads within 45 deg of the path (resp. of its reverse); SSM asks for
# the same lane, whose direction a car in it follows to well within that
FOLLOW_MAX_HEADING_DIFF_RAD = math.pi / 4.0
CROSSING_MIN_ANGLE_RAD = math.radians(10.0)  # heading lines closer to parallel do not cross (merge late)
MIN_CLOSING_SPEED_MPS = 1e-6  # m/s; TTC is inf unless the ego closes in faster than this
PENETRATION_GRID_M = 0.02  # m: sampling step of the true kerb penetration depth (error <= 1.4 cm)
ROAD_CLIP_MARGIN_M = 10.0  # m around the episode's footprints kept when clipping drivable_area


def _once_per_log(fn=None, *, keep: int = 4):
    """Memoise ``fn(log)`` on the identity of the last ``keep`` logs: every event of an episode asks for
    the same clearances (collision, at-fault collision, close call and kerb collision each read the
    kerb clearance; on Monaco one read cost 16 s) and the same boxes and box distances (6 reads per
    episode, 13 ms each on a demo cell; those keep one log: their polygons take ~0.8 KiB a box).
    Arrays come back read-only. ``@_once_per_log`` or ``@_once_per_log(keep=K)``."""
    if fn is None:
        return lambda f: _once_per_log(f, keep=keep)
    memo: dict[int, tuple] = {}

    def wrapper(log):
        hit = memo.get(id(log))
        if hit is not None and hit[0] is log:
            return hit[1]
        out = fn(log)
        for a in out if isinstance(out, tuple) else (out,):
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
        if len(memo) >= keep:
            memo.pop(next(iter(memo)))
        memo[id(log)] = (log, out)
        return out

    wrapper.__doc__, wrapper.__name__, wrapper.__wrapped__ = fn.__doc__, fn.__name__, fn
    return wrapper


# --------------------------------------------------------------------------------------------
# Boxes and distances
# --------------------------------------------------------------------------------------------
@_once_per_log(keep=1)
def ego_footprints(log: EpisodeLog) -> np.ndarray:
    """Ego boxes (N,) as shapely polygons: centre = rear axle + center_from_rear_axle ahead."""
    veh = log.vehicle
    ego = np.asarray(log.ego, dtype=float)
    cx, cy = rear_axle_to_center(ego[:, X], ego[:, Y], ego[:, THETA], veh.center_from_rear_axle)
    return shapely.polygons(box_corners(cx, cy, ego[:, THETA], veh.length, veh.width))


@_once_per_log(keep=1)
def agent_footprints(log: EpisodeLog) -> np.ndarray:
    """Agent boxes (M,) as shapely polygons, one per AgentTable row."""
    ag = log.agents
    if len(ag.step) == 0:
        return np.zeros(0, dtype=object)
    return shapely.polygons(box_corners(ag.x, ag.y, ag.theta, ag.length, ag.width))


@_once_per_log(keep=1)
def agent_distances(log: EpisodeLog) -> np.ndarray:
    """Shapely distance (M,) between each agent row's box and the ego box at the same step (m).

    0 when the boxes touch or overlap. Agents include parked / static vehicles and pedestrians:
    whatever the log put in ``log.agents``.
    """
    ag = log.agents
    if len(ag.step) == 0:
        return np.zeros(0)
    ego_polys = ego_footprints(log)
    return shapely.distance(ego_polys[np.asarray(ag.step, dtype=int)], agent_footprints(log))


@_once_per_log
def min_agent_distance(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray]:
    """Per step: distance (N,) to the nearest agent box (inf when none) and its id (N,, '' if none)."""
    n = len(log.times)
    dmin = np.full(n, np.inf)
    who = np.full(n, "", dtype=object)
    ag = log.agents
    if len(ag.step) == 0:
        return dmin, who
    d = agent_distances(log)
    step = np.asarray(ag.step, dtype=int)
    order = np.lexsort((d, step))  # by step, then distance
    first = order[np.r_[True, step[order][1:] != step[order][:-1]]]
    dmin[step[first]] = d[first]
    who[step[first]] = np.asarray(ag.id, dtype=object)[first]
    return dmin, who


def _road(log: EpisodeLog, ego_polys: np.ndarray):
    """``drivable_area`` clipped to the episode's surroundings (ROAD_CLIP_MARGIN_M), prepared."""
    xmin, ymin, xmax, ymax = shapely.total_bounds(ego_polys)
    m = ROAD_CLIP_MARGIN_M
    local = shapely.intersection(log.drivable_area, shapely.box(xmin - m, ymin - m, xmax + m, ymax + m))
    if shapely.is_empty(local):
        return None
    shapely.prepare(local)
    return local


def penetration_depth(boxes: np.ndarray, road) -> np.ndarray:
    """How far (m) each box (shapely polygons) reaches past the boundary of ``road``: the largest
    distance from ``road`` of any point of the box (0 when the box lies on the road).

    Not only the corners: a box edge that cuts across a rounded kerb corner has its deepest point
    inside the edge. Computed on the part of the box off the road, sampled on a
    PENETRATION_GRID_M grid plus its outline at that spacing (distance to the road is 1-Lipschitz, so the
    error is below PENETRATION_GRID_M / sqrt(2)).
    """
    out = np.zeros(len(boxes))
    off = shapely.difference(boxes, road)
    gap = shapely.distance(boxes, road)  # 0 for a box that touches the road
    for i in np.flatnonzero(~shapely.is_empty(off)):
        part = off[i]
        # every point of the box is within gap + the box's diagonal of a road point, so its nearest
        # road point lies in the box's bounds grown by that much: the distance to that piece of
        # road is the distance to the road, and far cheaper on a city's road surface
        bx0, by0, bx1, by1 = shapely.bounds(boxes[i])
        g = float(gap[i]) + math.hypot(bx1 - bx0, by1 - by0)
        near = shapely.intersection(road, shapely.box(bx0 - g, by0 - g, bx1 + g, by1 + g))
        xmin, ymin, xmax, ymax = part.bounds
        h = PENETRATION_GRID_M
        gx, gy = np.meshgrid(np.arange(xmin, xmax + h, h), np.arange(ymin, ymax + h, h))
        gx, gy = gx.ravel(), gy.ravel()
        inside = shapely.intersects_xy(part, gx, gy)
        edge = shapely.get_coordinates(shapely.segmentize(part, h))
        pts = np.concatenate([np.stack([gx[inside], gy[inside]], -1), edge])
        out[i] = float(shapely.distance(shapely.points(pts), near).max())
    return out


@_once_per_log
def road_boundary_clearance(log: EpisodeLog) -> np.ndarray | None:
    """Signed clearance (N,) of the ego footprint to the road boundary (m); None without drivable_area.

    The road boundary is the boundary of ``log.drivable_area`` as it is, without a tolerance: the
    road surface the network builds for the metrics (:func:`sncosim.roadmap.drivable_area`:
    lanes, junction shapes and the turning envelopes SUMO's own drivers sweep). Positive: the
    footprint lies on the road and this far from its boundary (exact, shapely distance to the
    boundary, which includes holes such as medians). Negative: the footprint reaches past the
    boundary and this is minus its penetration depth (:func:`penetration_depth`).
    ``clearance < paper.COLLISION_DISTANCE_M`` is the paper's kerb collision. Clearances are exact
    only up to ROAD_CLIP_MARGIN_M (the area is clipped to the episode's surroundings for speed).
    """
    if log.drivable_area is None:
        return None
    polys = ego_footprints(log)
    n = len(polys)
    if n == 0:
        return np.zeros(0)
    road = _road(log, polys)
    if road is None:
        return np.full(n, -np.inf)
    inside = shapely.within(polys, road)
    clearance = np.empty(n)
    if inside.any():
        clearance[inside] = shapely.distance(polys[inside], shapely.boundary(road))
    if (~inside).any():
        clearance[~inside] = -penetration_depth(polys[~inside], road)
    return clearance


# --------------------------------------------------------------------------------------------
# Encounters as SUMO's SSM device defines them: following, oncoming, crossing / merging
# --------------------------------------------------------------------------------------------
# Encounter kinds of one agent row (after SUMO's MSDevice_SSM::EncounterType, see docs/results.md)
FOLLOWING, CROSSING = "following", "crossing"


@dataclass(frozen=True)
class AgentEncounters:
    """Per agent row (M,) of ``log.agents``: the encounter with the ego as SSM classifies it.

    ``kind``: FOLLOWING (the agent leads in the ego's path), CROSSING (its path crosses or merges
    into the ego's, or it is already in the ego's path at an angle), '' (none). ``gap``:
    following: bumper gap along the ego's path (m);
    crossing: the ego's distance to the conflict area entry (m, < 0 once inside).
    ``ttc`` (s, inf when SSM writes NA). ``foe_entry``: crossing only, the agent's distance to
    the conflict area entry (m, NaN otherwise).
    """

    kind: np.ndarray
    gap: np.ndarray
    ttc: np.ndarray
    foe_entry: np.ndarray


def _path(log: EpisodeLog) -> tuple[shapely.LineString, np.ndarray, np.ndarray]:
    """The ego's path (the route centre line) as a LineString, its arc lengths and headings."""
    line = np.asarray(log.route_centerline, dtype=float)
    return shapely.LineString(line), polyline_arclength(line), np.arctan2(*np.diff(line, axis=0).T[::-1])


def _on_path(path: shapely.LineString, arclength: np.ndarray, headings: np.ndarray, xy: np.ndarray):
    """Arc length s (M,), signed lateral offset d (M,) and path heading (M,) of points on the path."""
    line = np.asarray(path.coords)
    s = shapely.line_locate_point(path, shapely.points(xy))
    foot, heading = interpolate_polyline(line, arclength, s)
    rel = xy - foot
    d = -rel[:, 0] * np.sin(heading) + rel[:, 1] * np.cos(heading)
    return s, d, heading


def agent_encounters(log: EpisodeLog) -> AgentEncounters:
    """Classify every agent row against the ego at the same step, as SUMO's SSM device does.

    Path: the ego drives along its route (``log.route_centerline``); positions are taken in that
    path's frame (arc length s, lateral offset d), so following is measured along the lane through
    turns, not along the straight line ahead. The ego's front bumper is at s_e (offset d_e).
    Only vehicles take part (SSM ignores persons); only agents within SSM_RANGE_M of s_e.

    - *In the path*: the agent box projected on the path's normal overlaps the ego's width widened
      by LEADER_LATERAL_MARGIN_M on each side (``|d_a - d_e| < W/2 + ext_lat + margin``).
      Bumper gap g = s_a - ext_lon - s_e (the agent's near edge along the path).
      FOLLOWING when g >= 0 and its heading is within FOLLOW_MAX_HEADING_DIFF_RAD of the path's:
      TTC = g / (v_e - v_a cos dth) if that closing speed is > 0 (SSM ``computeTTC``), else NA.
      Heading against the path (within the same angle of reversed): no encounter (SSM's
      ONCOMING is only computed for a vehicle driving on the opposite lane, which SUMO's drivers
      here never do; a car coming the other way through a junction the ego turns across is a
      CROSSING, found below). In the path at a larger angle: a vehicle already in the conflict
      area, handled as CROSSING with foe entry <= 0.
    - *Crossing / merging* (SSM ``determineTTCandDRAC``, CROSSING_LEADER / _FOLLOWER and the
      entered-conflict-area states): the agent's heading line meets the ego's path at the
      conflict point c (arc length s_c, agent coordinate u_c along its heading from its centre),
      at an angle of at least CROSSING_MIN_ANGLE_RAD. Conflict area: SSM's, the other vehicle's
      width long on each path. Ego: entry e_in = s_c - s_e - W_a/2, exit e_out = e_in + W_a + L_e.
      Agent: entry f_in = u_c - L_a/2 - W_e/2, exit f_out = f_in + W_e + L_a. Times at constant
      speed (t = dist / v, inf at standstill; 0 once past the entry). The later to arrive is the
      follower; if it arrives before the leader has left (t_follower_in <= t_leader_out),
      TTC = follower's entry distance / its speed, else NA; NA too once both are inside (SSM's
      BOTH_ENTERED_CONFLICT_AREA has no TTC branch). The merging
      case ``leader exits before follower enters`` then becomes a following encounter once the
      agent is in the path.
    """
    ag = log.agents
    m = len(ag.step)
    kind = np.full(m, "", dtype=object)
    gap = np.full(m, np.inf)
    ttc = np.full(m, np.inf)
    foe_entry = np.full(m, np.nan)
    if m == 0 or len(log.times) == 0 or len(log.route_centerline) < 2:
        return AgentEncounters(kind, gap, ttc, foe_entry)
    veh = log.vehicle
    ego = np.asarray(log.ego, dtype=float)
    path, arclen, headings = _path(log)
    front = np.stack(rear_axle_to_center(ego[:, X], ego[:, Y], ego[:, THETA], veh.front_from_rear_axle), -1)
    s_front, d_front, _ = _on_path(path, arclen, headings, front)
    step = np.asarray(ag.step, dtype=int)
    ev = ego[step, V]
    se, de = s_front[step], d_front[step]
    axy = np.stack([np.asarray(ag.x, dtype=float), np.asarray(ag.y, dtype=float)], -1)
    sa, da, ha = _on_path(path, arclen, headings, axy)
    th = np.asarray(ag.theta, dtype=float)
    dth = np.asarray(wrap_angle(th - ha))
    hl, hw = np.asarray(ag.length, dtype=float) / 2.0, np.asarray(ag.width, dtype=float) / 2.0
    va = np.asarray(ag.v, dtype=float)
    ext_lon = hl * np.abs(np.cos(dth)) + hw * np.abs(np.sin(dth))
    ext_lat = hl * np.abs(np.sin(dth)) + hw * np.abs(np.cos(dth))
    vehicle = np.asarray(ag.kind, dtype=object) != AgentKind.PEDESTRIAN.value
    near = vehicle & (np.hypot(axy[:, 0] - front[step, 0], axy[:, 1] - front[step, 1]) < SSM_RANGE_M)

    # in the path: following; oncoming (SSM's ONCOMING exists only for driving on the opposite
    # lane, which SUMO's drivers here never do) is no encounter; at an angle: crossing (below)
    g = sa - ext_lon - se
    in_band = near & (np.abs(da - de) < veh.width / 2.0 + ext_lat + LEADER_LATERAL_MARGIN_M)
    ahead = in_band & (g >= 0.0) & (sa > se)
    follow = ahead & (np.abs(dth) < FOLLOW_MAX_HEADING_DIFF_RAD)
    opposite = in_band & (np.abs(dth) > math.pi - FOLLOW_MAX_HEADING_DIFF_RAD)
    kind[follow] = FOLLOWING
    gap[follow] = g[follow]
    closing = ev - va * np.cos(dth)
    ok = follow & (closing > MIN_CLOSING_SPEED_MPS)
    ttc[ok] = g[ok] / closing[ok]

    # crossing / merging: the agent's heading line against the ego's path
    c, s = np.cos(th), np.sin(th)
    reach = SSM_RANGE_M
    rays = shapely.linestrings(
        np.stack([axy - np.stack([c, s], -1) * (hl + veh.width)[:, None], axy + np.stack([c, s], -1) * reach], 1)
    )
    cand = near & ~follow & ~opposite & ~(in_band & (sa < se - veh.length))
    rows = np.flatnonzero(cand)
    if len(rows):
        hits = shapely.intersection(rays[rows], path)
        pts, which = shapely.get_parts(hits, return_index=True)
        keep = shapely.get_type_id(pts) == 0  # points only (a collinear overlap is no crossing)
        pts, which = pts[keep], which[keep]
        if len(pts):
            r = rows[which]
            pxy = shapely.get_coordinates(pts)
            s_c = shapely.line_locate_point(path, pts)
            _, h_c = interpolate_polyline(np.asarray(path.coords), arclen, s_c)
            angle = np.abs(np.asarray(wrap_angle(th[r] - h_c)))
            angle = np.minimum(angle, math.pi - angle)
            u_c = (pxy[:, 0] - axy[r, 0]) * c[r] + (pxy[:, 1] - axy[r, 1]) * s[r]
            e_in = s_c - se[r] - hw[r]
            e_out = e_in + 2.0 * hw[r] + veh.length
            f_in = u_c - hl[r] - veh.width / 2.0
            f_out = f_in + veh.width + 2.0 * hl[r]
            valid = (angle >= CROSSING_MIN_ANGLE_RAD) & (e_out > 0.0) & (f_out > 0.0) & (e_in < reach)
            # the first conflict along the ego's path per row
            order = np.lexsort((s_c, ~valid, r))
            first = order[np.r_[True, r[order][1:] != r[order][:-1]]]
            first = first[valid[first]]
            rr = r[first]
            ttc_c = _crossing_ttc(e_in[first], e_out[first], ev[rr], f_in[first], f_out[first], va[rr])
            kind[rr] = CROSSING
            gap[rr] = e_in[first]
            foe_entry[rr] = f_in[first]
            ttc[rr] = ttc_c
    return AgentEncounters(kind, gap, ttc, foe_entry)


def _crossing_ttc(e_in, e_out, ve, f_in, f_out, vf) -> np.ndarray:
    """SSM's crossing TTC (s, inf = NA) from entry / exit distances (m) and speeds (m/s)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        def times(d_in, d_out, v):
            moving = v > MIN_CLOSING_SPEED_MPS
            t_in = np.where(d_in <= 0.0, 0.0, np.where(moving, d_in / np.where(moving, v, 1.0), np.inf))
            t_out = np.where(moving, d_out / np.where(moving, v, 1.0), np.inf)
            return t_in, t_out

        te_in, te_out = times(e_in, e_out, ve)
        tf_in, tf_out = times(f_in, f_out, vf)
    ego_follows = te_in > tf_in  # the later to arrive is the follower (ties: the ego leads)
    both_in = (e_in <= 0.0) & (f_in <= 0.0)
    f_dist, f_speed = np.where(ego_follows, e_in, f_in), np.where(ego_follows, ve, vf)
    follower_in = np.where(ego_follows, te_in, tf_in)
    leader_out = np.where(ego_follows, tf_out, te_out)
    conflict = (follower_in <= leader_out) & np.isfinite(follower_in)
    out = np.full(len(e_in), np.inf)
    ok = conflict & (f_speed > MIN_CLOSING_SPEED_MPS)
    out[ok] = np.maximum(f_dist[ok], 0.0) / f_speed[ok]
    out[both_in] = np.inf  # SSM: BOTH_ENTERED_CONFLICT_AREA has no TTC (NA)
    return out


@dataclass(frozen=True)
class StepEncounters:
    """Per step (N,): the smallest TTC (s) over all encounters and whose it is, the time headway
    (s, TGAP) and space gap (m, SGAP) to the leader and the leader's id ('' / inf when none)."""

    ttc: np.ndarray
    ttc_partner: np.ndarray
    ttc_kind: np.ndarray
    headway: np.ndarray
    space_gap: np.ndarray
    leader: np.ndarray


def step_encounters(log: EpisodeLog, enc: AgentEncounters | None = None) -> StepEncounters:
    """Reduce :func:`agent_encounters` per step: min TTC over every encounter; the leader is
    the nearest FOLLOWING agent (smallest gap), headway = gap / v_e (SSM's TGAP; inf when
    v_e <= HEADWAY_MIN_SPEED_MPS)."""
    n = len(log.times)
    ttc = np.full(n, np.inf)
    partner = np.full(n, "", dtype=object)
    tkind = np.full(n, "", dtype=object)
    headway = np.full(n, np.inf)
    sgap = np.full(n, np.inf)
    leader = np.full(n, "", dtype=object)
    ag = log.agents
    if len(ag.step) == 0 or n == 0:
        return StepEncounters(ttc, partner, tkind, headway, sgap, leader)
    enc = agent_encounters(log) if enc is None else enc
    step = np.asarray(ag.step, dtype=int)
    ids = np.asarray(ag.id, dtype=object)
    r = _nearest_per_step(np.isfinite(enc.ttc), enc.ttc, step)
    ttc[step[r]] = enc.ttc[r]
    partner[step[r]] = ids[r]
    tkind[step[r]] = enc.kind[r]
    r = _nearest_per_step(enc.kind == FOLLOWING, enc.gap, step)
    leader[step[r]] = ids[r]
    sgap[step[r]] = enc.gap[r]
    ev = np.asarray(log.ego, dtype=float)[step[r], V]
    moving = ev > HEADWAY_MIN_SPEED_MPS
    headway[step[r[moving]]] = enc.gap[r[moving]] / ev[moving]
    return StepEncounters(ttc, partner, tkind, headway, sgap, leader)


def ttc_and_headway(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step: min TTC (N,) over SSM encounters, time headway (N,) to the leader (s, inf when
    undefined) and the leader's id (N,). See :func:`agent_encounters`."""
    e = step_encounters(log)
    return e.ttc, e.headway, e.leader


def _nearest_per_step(mask: np.ndarray, key: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Rows (agent-table indices) of the smallest ``key`` per step among the rows where ``mask`` holds."""
    rows = np.flatnonzero(mask)
    order = rows[np.lexsort((key[rows], step[rows]))]
    return order[np.r_[True, step[order][1:] != step[order][:-1]]] if len(order) else order


# --------------------------------------------------------------------------------------------
# Route
# --------------------------------------------------------------------------------------------
def route_arclength(log: EpisodeLog, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length s (M,) and signed lateral offset d (M,) of points on ``log.route_centerline``."""
    s, d, _ = project_to_polyline(xy, np.asarray(log.route_centerline, dtype=float))
    return s, d


def route_lane_distance(log: EpisodeLog, xy: np.ndarray) -> np.ndarray:
    """Distance (M,) of points to the nearest centre line of the route's lanes (m).

    Any car lane of a route edge or a junction lane between route edges counts
    (``log.route_lanes``), so a lane change does not move the ego away from its route. Without
    ``route_lanes`` the distance to ``log.route_centerline``.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not log.route_lanes:
        return np.abs(route_arclength(log, xy)[1])
    lanes = shapely.multilinestrings([shapely.linestrings(c) for c in log.route_lanes])
    shapely.prepare(lanes)
    return shapely.distance(shapely.points(xy), lanes)
