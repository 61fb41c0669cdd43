"""The geometry the events measure on an episode log: ego and agent boxes, box distances, the
kerb clearance, in-path encounters (TTC, time headway) and the projection onto the route.

Pure functions over :class:`sncosim.types.EpisodeLog`, vectorised over steps with shapely /
numpy. Conventions: ego pose = rear-axle centre, agent pose = box centre, theta CCW from +x, SI
units. The events that use them and the paper's thresholds are in :mod:`sncosim.metrics.events`.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from sncosim.geometry import box_corners, project_to_polyline, rear_axle_to_center, wrap_angle
from sncosim.types import THETA, EpisodeLog, V, X, Y

# Choices of this harness, not the paper's (documented where used):
CURB_TOLERANCE_M = 0.5  # m the kerb line lies outside the lane-union drivable area (see events.collision)
HEADWAY_MIN_SPEED_MPS = 0.5  # m/s; below it the time headway gap / v_ego is undefined (inf)
LEADER_LATERAL_MARGIN_M = 0.2  # m of lateral slack for "in the ego's path" (see ttc_and_headway())
LEADER_MAX_HEADING_DIFF_RAD = math.pi / 2.0  # a leader heads within 90 deg of the ego
MIN_CLOSING_SPEED_MPS = 1e-6  # m/s; TTC is inf unless the ego closes in faster than this
ROAD_CLIP_MARGIN_M = 10.0  # m around the episode's footprints kept when clipping drivable_area


# --------------------------------------------------------------------------------------------
# Boxes and distances
# --------------------------------------------------------------------------------------------
def ego_footprints(log: EpisodeLog) -> np.ndarray:
    """Ego boxes (N,) as shapely polygons: centre = rear axle + center_from_rear_axle ahead."""
    veh = log.vehicle
    ego = np.asarray(log.ego, dtype=float)
    cx, cy = rear_axle_to_center(ego[:, X], ego[:, Y], ego[:, THETA], veh.center_from_rear_axle)
    return shapely.polygons(box_corners(cx, cy, ego[:, THETA], veh.length, veh.width))


def agent_footprints(log: EpisodeLog) -> np.ndarray:
    """Agent boxes (M,) as shapely polygons, one per AgentTable row."""
    ag = log.agents
    if len(ag.step) == 0:
        return np.zeros(0, dtype=object)
    return shapely.polygons(box_corners(ag.x, ag.y, ag.theta, ag.length, ag.width))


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


def _kerb(log: EpisodeLog, ego_polys: np.ndarray):
    """The kerb region: ``drivable_area`` near the episode, buffered outward by CURB_TOLERANCE_M."""
    area = log.drivable_area
    xmin, ymin, xmax, ymax = shapely.total_bounds(ego_polys)
    m = ROAD_CLIP_MARGIN_M
    local = shapely.intersection(area, shapely.box(xmin - m, ymin - m, xmax + m, ymax + m))
    if shapely.is_empty(local):
        return None
    kerb = shapely.buffer(local, CURB_TOLERANCE_M)
    shapely.prepare(kerb)
    return kerb


def road_boundary_clearance(log: EpisodeLog) -> np.ndarray | None:
    """Signed clearance (N,) of the ego footprint to the kerb line (m); None without drivable_area.

    Kerb = ``drivable_area`` buffered outward by CURB_TOLERANCE_M. Positive: the footprint is
    inside the kerb and this far from it (exact, shapely distance to the kerb boundary, which
    includes holes such as medians). Negative: the footprint crosses the kerb and its farthest
    corner lies this far beyond it. ``clearance < paper.COLLISION_DISTANCE_M`` is exactly "the
    footprint is not within ``kerb.buffer(-COLLISION_DISTANCE_M)``", computed without the
    polygonal approximation of a negative buffer. Clearances are exact only up to
    ROAD_CLIP_MARGIN_M (the area is clipped to the episode's surroundings for speed).
    """
    if log.drivable_area is None:
        return None
    polys = ego_footprints(log)
    kerb = _kerb(log, polys)
    n = len(polys)
    if kerb is None:
        return np.full(n, -np.inf)
    inside = shapely.within(polys, kerb)
    clearance = np.empty(n)
    if inside.any():
        clearance[inside] = shapely.distance(polys[inside], shapely.boundary(kerb))
    if (~inside).any():
        corners = shapely.get_coordinates(polys[~inside]).reshape(-1, 5, 2)[:, :4]
        overhang = shapely.distance(shapely.points(corners), kerb).max(axis=1)
        clearance[~inside] = -overhang
    return clearance


# --------------------------------------------------------------------------------------------
# In-path encounters: time-to-collision and time headway
# --------------------------------------------------------------------------------------------
def ttc_and_headway(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step time-to-collision (N,), time headway (N,) (s, inf when undefined) and leader id (N,).

    Defined as SUMO's SSM device does for a following encounter (TTC, SGAP, TGAP), so the two can
    be cross-checked (align SSM's record at t with the state read after the step ending at
    t + dt, see sumo.md "Oracles"):

    - Each agent box centre is expressed in the ego frame (origin rear axle, x along heading).
      It is *in the ego's path* when its longitudinal coordinate is > 0 and its box, projected
      on the ego's lateral axis, overlaps the ego's width widened by LEADER_LATERAL_MARGIN_M on
      each side: ``|lat| < W_ego/2 + (L/2)|sin dth| + (W/2)|cos dth| + margin`` (for an aligned
      agent: half widths + margin).
    - Bumper gap = longitudinal distance from the ego's front bumper to the agent's rear edge
      along the ego heading, ``lon - (L/2)|cos dth| - (W/2)|sin dth| - front_from_rear_axle``.
      Only agents with gap >= 0 are *ahead*: a box overlapping the ego longitudinally is beside
      it (or in contact), which the distance criteria of close_call / collision cover.
    - The nearest in-path agent (smallest gap) gives the TTC = gap / (v_ego - v_agent cos dth)
      when that closing speed is > 0, else inf. It may be oncoming (head-on in the path), which
      only makes the closing speed larger.
    - The nearest in-path agent heading within 90 deg of the ego is the *leader*; headway (SSM's
      TGAP) = gap / v_ego when v_ego > HEADWAY_MIN_SPEED_MPS, else inf. An oncoming vehicle is
      never a leader; a vehicle in the neighbouring lane is not in the path.
    - A crossing agent (|dth| near 90 deg) currently in the path is treated as an obstacle at its
      current position (closing speed ~ v_ego). That is more conservative than SSM's crossing
      encounters, which extrapolate both paths to the conflict point: cross-check against SSM on
      following encounters only.

    Speeds: ego ``log.ego[:, V]``, agents ``log.agents.v`` (along their own heading).
    """
    ttc, headway, leader, _ = path_encounters(log)
    return ttc, headway, leader


def _nearest_per_step(mask: np.ndarray, gap: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Rows (agent-table indices) of the smallest ``gap`` per step among the rows where ``mask`` holds."""
    rows = np.flatnonzero(mask)
    order = rows[np.lexsort((gap[rows], step[rows]))]
    return order[np.r_[True, step[order][1:] != step[order][:-1]]] if len(order) else order


def path_encounters(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`ttc_and_headway` plus the id (N,) of the in-path agent the TTC refers to."""
    n = len(log.times)
    ttc = np.full(n, np.inf)
    headway = np.full(n, np.inf)
    leader = np.full(n, "", dtype=object)
    partner = np.full(n, "", dtype=object)
    ag = log.agents
    if len(ag.step) == 0 or n == 0:
        return ttc, headway, leader, partner
    veh = log.vehicle
    ego = np.asarray(log.ego, dtype=float)
    step = np.asarray(ag.step, dtype=int)
    ex, ey, eth, ev = ego[step, X], ego[step, Y], ego[step, THETA], ego[step, V]
    c, s = np.cos(eth), np.sin(eth)
    dx, dy = np.asarray(ag.x) - ex, np.asarray(ag.y) - ey
    lon = dx * c + dy * s
    lat = -dx * s + dy * c
    dth = np.asarray(wrap_angle(np.asarray(ag.theta) - eth))
    hl, hw = np.asarray(ag.length) / 2.0, np.asarray(ag.width) / 2.0
    ext_lon = hl * np.abs(np.cos(dth)) + hw * np.abs(np.sin(dth))
    ext_lat = hl * np.abs(np.sin(dth)) + hw * np.abs(np.cos(dth))
    gap = lon - ext_lon - veh.front_from_rear_axle
    lateral_overlap = np.abs(lat) < veh.width / 2.0 + ext_lat + LEADER_LATERAL_MARGIN_M
    in_path = (lon > 0.0) & (gap >= 0.0) & lateral_overlap
    closing = ev - np.asarray(ag.v) * np.cos(dth)
    is_leader = in_path & (np.abs(dth) < LEADER_MAX_HEADING_DIFF_RAD)
    ids = np.asarray(ag.id, dtype=object)
    r = _nearest_per_step(in_path, gap, step)
    ok = closing[r] > MIN_CLOSING_SPEED_MPS
    ttc[step[r[ok]]] = gap[r[ok]] / closing[r[ok]]
    partner[step[r]] = ids[r]
    r = _nearest_per_step(is_leader, gap, step)
    leader[step[r]] = ids[r]
    moving = ev[r] > HEADWAY_MIN_SPEED_MPS
    headway[step[r[moving]]] = gap[r[moving]] / ev[r[moving]]
    return ttc, headway, leader, partner


# --------------------------------------------------------------------------------------------
# Route
# --------------------------------------------------------------------------------------------
def route_arclength(log: EpisodeLog, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length s (M,) and signed lateral offset d (M,) of points on ``log.route_centerline``."""
    s, d, _ = project_to_polyline(xy, np.asarray(log.route_centerline, dtype=float))
    return s, d
