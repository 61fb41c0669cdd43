"""The paper's five closed-loop events (Vitelli et al. 2022, SafetyNet, section IV-B "Metrics").

Every event is a pure function ``fn(log: EpisodeLog) -> EventResult``; nothing here imports
libsumo. Conventions follow :mod:`sncosim.types`: ego pose = rear-axle centre, agent pose = box
centre, theta CCW from +x, SI units.

The paper's wording (IV-B), and where each threshold below comes from:

1. *Collisions*: "the simulated SDV is < 5cm from the road boundaries, static obstacles, or agents."
2. *Close-calls*: "no collision, but either gets within 25cm of another agent, has a
   time-to-collision < 1.5s, or has a time headway to another agent < 1s."
3. *Discomfort braking*: "the simulated SDV's jerk drops below -5 m/s^3."
4. *Passiveness*: "travels slower than its behavior in the dataset by < -5m/s and it is spatially
   behind its dataset position."
5. *Off road events*: "deviates from the dataset route center line by > 10m."

Each event is binary per episode ("scene"); ``first_time`` is the simulation time (s) of the first
step at which it holds and ``value`` is the worst measured quantity over the episode (see each
function). Rates per 1,000 miles are in :mod:`sncosim.metrics.rates`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely

from sncosim.geometry import box_corners, project_to_polyline, rear_axle_to_center, wrap_angle
from sncosim.types import JERK, THETA, EpisodeLog, V, X, Y

# --------------------------------------------------------------------------------------------
# Thresholds (paper, section IV-B "Metrics", unless stated otherwise)
# --------------------------------------------------------------------------------------------
COLLISION_DISTANCE_M = 0.05  # paper: "< 5cm from the road boundaries, static obstacles, or agents"
CLOSE_CALL_DISTANCE_M = 0.25  # paper: "gets within 25cm of another agent"
CLOSE_CALL_TTC_S = 1.5  # paper: "time-to-collision < 1.5s"
CLOSE_CALL_HEADWAY_S = 1.0  # paper: "time headway to another agent < 1s"
DISCOMFORT_JERK = -5.0  # m/s^3, paper: "jerk drops below -5m/s^3"
PASSIVE_SPEED_DELTA = 5.0  # m/s, paper: "slower than its behavior in the dataset by < -5m/s"
OFF_ROUTE_DISTANCE_M = 10.0  # paper: "deviates from the dataset route center line by > 10m"

# Not in the paper (choices of this harness, documented where used):
CURB_TOLERANCE_M = 0.5  # m the kerb line lies outside the lane-union drivable area (see collision())
HEADWAY_MIN_SPEED_MPS = 0.5  # m/s; below it the time headway gap / v_ego is undefined (inf)
LEADER_LATERAL_MARGIN_M = 0.2  # m of lateral slack for "in the ego's path" (see ttc_and_headway())
LEADER_MAX_HEADING_DIFF_RAD = math.pi / 2.0  # a leader heads within 90 deg of the ego
MIN_CLOSING_SPEED_MPS = 1e-6  # m/s; TTC is inf unless the ego closes in faster than this
ROAD_CLIP_MARGIN_M = 10.0  # m around the episode's footprints kept when clipping drivable_area

METERS_PER_MILE = 1609.344

EVENT_NAMES = ("collision", "close_call", "discomfort_braking", "passiveness", "off_route")


@dataclass(frozen=True)
class EventResult:
    """Outcome of one event on one episode.

    ``fired``: the binary event; ``first_time``: time (s) of its first step, None if not fired;
    ``value``: the worst measured quantity over the episode (unit per event, see its function);
    ``detail``: a human-readable sentence; ``other``: the counterpart, machine-readable
    (agent id, ``'road_boundary'``, ...; '' when none).
    """

    fired: bool
    first_time: float | None
    value: float
    detail: str
    other: str = ""


# --------------------------------------------------------------------------------------------
# Shared geometry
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
    corner lies this far beyond it. ``clearance < COLLISION_DISTANCE_M`` is exactly "the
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


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _time(log: EpisodeLog, k: int | None) -> float | None:
    return None if k is None else float(log.times[k])


# --------------------------------------------------------------------------------------------
# 1. Collision
# --------------------------------------------------------------------------------------------
def collision(log: EpisodeLog) -> EventResult:
    """Ego footprint < COLLISION_DISTANCE_M (5 cm, paper) from an agent box or the road boundary.

    (a) Agents: shapely distance between the ego box (VehicleParams length/width, centred
    ``center_from_rear_axle`` ahead of the rear axle) and every agent box at the same step.
    (b) Road boundary (skipped when ``log.drivable_area`` is None): SUMO's lane union is not a
    kerb. Measured (docs: sumo.md "Map geometry"), SUMO's own cars come within 5 cm of the naive
    lane-plus-junction union in about half of their junction turns (they touch, never cross, it on
    a netgenerate grid). So the kerb is modelled as ``drivable_area`` buffered outward by
    CURB_TOLERANCE_M = 0.5 m, and the event fires when the footprint comes within 5 cm of
    crossing it. Why 0.5 m: (1) it clears every touch of the naive boundary by SUMO's reference
    driver on the grid with a 0.45 m margin, so the reference scores no boundary collisions
    there; (2) it is about the width of a gutter / the painted edge-line-to-kerb-face offset of
    an urban street (0.3-0.6 m), i.e. tyres rolling over the gutter are not a kerb strike;
    (3) it is small next to a cut corner: a footprint that mounts the sidewalk by half a car
    width (~1 m) still fires. Not covered: SUMO's own 1.37 m overshoot on the Bologna
    turnaround lane ``:47_1_0`` — ego routes should avoid turnarounds.

    ``value``: the smallest clearance over the episode (m): agent distance (0 when overlapping)
    or signed kerb clearance (negative beyond the kerb), whichever is smaller.
    ``other``: the agent id, or ``'road_boundary'``, of the first step's closest contact.
    """
    n = len(log.times)
    d_agent, who = min_agent_distance(log)
    d_road = road_boundary_clearance(log)
    if d_road is None:
        d_road = np.full(n, np.inf)
    road_is_min = d_road < d_agent
    d = np.where(road_is_min, d_road, d_agent)
    names = np.where(road_is_min, "road_boundary", who)
    value = float(d.min()) if n else math.inf
    k = _first(d < COLLISION_DISTANCE_M)
    if k is None:
        return EventResult(False, None, value, f"no collision (min clearance {value:.3f} m)")
    other = str(names[k])
    kind = "road boundary (kerb)" if other == "road_boundary" else f"agent {other}"
    return EventResult(True, _time(log, k), value, f"{kind} at t={log.times[k]:.2f} s, clearance {d[k]:.3f} m", other)


# --------------------------------------------------------------------------------------------
# 2. Close call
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
    ttc, headway, leader, _ = _path_encounters(log)
    return ttc, headway, leader


def _path_encounters(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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

    def nearest(mask: np.ndarray) -> np.ndarray:
        rows = np.flatnonzero(mask)
        order = rows[np.lexsort((gap[rows], step[rows]))]
        return order[np.r_[True, step[order][1:] != step[order][:-1]]] if len(order) else order

    r = nearest(in_path)
    ok = closing[r] > MIN_CLOSING_SPEED_MPS
    ttc[step[r[ok]]] = gap[r[ok]] / closing[r[ok]]
    partner[step[r]] = ids[r]
    r = nearest(is_leader)
    leader[step[r]] = ids[r]
    moving = ev[r] > HEADWAY_MIN_SPEED_MPS
    headway[step[r[moving]]] = gap[r[moving]] / ev[r[moving]]
    return ttc, headway, leader, partner


def close_call(log: EpisodeLog) -> EventResult:
    """No collision in the episode, but (a) within CLOSE_CALL_DISTANCE_M (25 cm) of an agent box,
    (b) TTC < CLOSE_CALL_TTC_S (1.5 s) or (c) headway < CLOSE_CALL_HEADWAY_S (1 s) to a leader.

    "no collision" is read at the episode level (the paper's events are binary per scene and it
    lists close calls as the no-collision case): an episode with a collision never counts a close
    call; ``detail`` then says the close call was suppressed. TTC and headway: see
    :func:`ttc_and_headway`. The road boundary plays no part (the paper says "another agent").

    ``value``: the minimum TTC over the episode (s, inf if never closing in on anything);
    ``detail`` also gives the minimum distance and headway; ``other``: the agent involved at the
    first firing step.
    """
    d, who = min_agent_distance(log)
    ttc, headway, leader, partner = _path_encounters(log)
    near, fast, tight = d < CLOSE_CALL_DISTANCE_M, ttc < CLOSE_CALL_TTC_S, headway < CLOSE_CALL_HEADWAY_S
    value = float(ttc.min()) if len(ttc) else math.inf
    stats = (
        f"min distance {d.min() if len(d) else math.inf:.3f} m, min TTC {value:.2f} s, "
        f"min headway {headway.min() if len(headway) else math.inf:.2f} s"
    )
    k = _first(near | fast | tight)
    if k is None:
        return EventResult(False, None, value, f"no close call ({stats})")
    if collision(log).fired:
        return EventResult(False, None, value, f"suppressed: the episode has a collision ({stats})")
    causes = [name for name, m in (("distance", near), ("ttc", fast), ("headway", tight)) if m[k]]
    other = str(who[k]) if near[k] else str(partner[k]) if fast[k] else str(leader[k])
    return EventResult(
        True, _time(log, k), value, f"{'+'.join(causes)} at t={log.times[k]:.2f} s with {other} ({stats})", other
    )


# --------------------------------------------------------------------------------------------
# 3. Discomfort braking
# --------------------------------------------------------------------------------------------
def discomfort_braking(log: EpisodeLog) -> EventResult:
    """Ego jerk below DISCOMFORT_JERK (-5 m/s^3, paper).

    Uses the logged JERK column of ``log.ego`` as is: it is the jerk the controller / vehicle
    model actually commanded and integrated, not a finite difference of logged accelerations, so a
    one-step spike in it is real (finite differences of a at 0.1 s would amplify noise 10x and
    are not used). NaN entries are ignored. ``value``: the minimum jerk (m/s^3).
    """
    jerk = np.asarray(log.ego, dtype=float)[:, JERK]
    valid = ~np.isnan(jerk)
    value = float(jerk[valid].min()) if valid.any() else math.nan
    k = _first(valid & (jerk < DISCOMFORT_JERK))
    if k is None:
        return EventResult(False, None, value, f"no discomfort braking (min jerk {value:.2f} m/s^3)")
    return EventResult(True, _time(log, k), value, f"jerk {jerk[k]:.2f} m/s^3 at t={log.times[k]:.2f} s")


# --------------------------------------------------------------------------------------------
# 4. Passiveness
# --------------------------------------------------------------------------------------------
def route_arclength(log: EpisodeLog, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length s (M,) and signed lateral offset d (M,) of points on ``log.route_centerline``."""
    s, d, _ = project_to_polyline(xy, np.asarray(log.route_centerline, dtype=float))
    return s, d


def passiveness(log: EpisodeLog) -> EventResult:
    """Ego slower than the logged (reference) ego by more than PASSIVE_SPEED_DELTA (5 m/s, paper)
    while spatially behind it.

    Both rear axles are projected onto ``log.route_centerline``; behind = ego arc length <
    reference arc length. Rows where ``reference_ego`` is NaN (the log had ended) are ignored.
    Without a reference the event cannot be computed: fired False, value NaN, detail 'no
    reference'. ``value``: the largest speed deficit v_ref - v_ego (m/s) while behind (NaN if
    never behind).
    """
    ref = log.reference_ego
    if ref is None:
        return EventResult(False, None, math.nan, "no reference")
    ref = np.asarray(ref, dtype=float)
    ego = np.asarray(log.ego, dtype=float)
    valid = ~np.isnan(ref[:, [X, Y, V]]).any(axis=1) & ~np.isnan(ego[:, [X, Y, V]]).any(axis=1)
    n = len(ego)
    behind = np.zeros(n, dtype=bool)
    deficit = np.full(n, np.nan)
    if valid.any():
        s_ego, _ = route_arclength(log, ego[valid][:, [X, Y]])
        s_ref, _ = route_arclength(log, ref[valid][:, [X, Y]])
        behind[valid] = s_ego < s_ref
        deficit[valid] = ref[valid, V] - ego[valid, V]
    value = float(np.nanmax(deficit[behind])) if behind.any() else math.nan
    k = _first(behind & (deficit > PASSIVE_SPEED_DELTA))
    if k is None:
        return EventResult(False, None, value, f"not passive (max deficit while behind {value:.2f} m/s)")
    return EventResult(
        True, _time(log, k), value, f"{deficit[k]:.2f} m/s slower than the log and behind it at t={log.times[k]:.2f} s"
    )


# --------------------------------------------------------------------------------------------
# 5. Off-route
# --------------------------------------------------------------------------------------------
def off_route(log: EpisodeLog) -> EventResult:
    """Ego rear axle farther than OFF_ROUTE_DISTANCE_M (10 m, paper) from ``log.route_centerline``.

    The paper says "the dataset route center line"; here that is the route's lane centre line
    the scene was built with. ``value``: the largest distance (m).
    """
    ego = np.asarray(log.ego, dtype=float)
    if len(ego) == 0:
        return EventResult(False, None, 0.0, "empty episode")
    _, d = route_arclength(log, ego[:, [X, Y]])
    dist = np.abs(d)
    value = float(dist.max())
    k = _first(dist > OFF_ROUTE_DISTANCE_M)
    if k is None:
        return EventResult(False, None, value, f"on route (max deviation {value:.2f} m)")
    return EventResult(
        True, _time(log, k), value, f"{dist[k]:.2f} m from the route centre line at t={log.times[k]:.2f} s"
    )


# --------------------------------------------------------------------------------------------
# All events, distance
# --------------------------------------------------------------------------------------------
EVENT_FUNCTIONS: dict[str, Callable[[EpisodeLog], EventResult]] = {
    "collision": collision,
    "close_call": close_call,
    "discomfort_braking": discomfort_braking,
    "passiveness": passiveness,
    "off_route": off_route,
}


def evaluate_all(log: EpisodeLog) -> dict[str, EventResult]:
    """All five events, in EVENT_NAMES order."""
    return {name: EVENT_FUNCTIONS[name](log) for name in EVENT_NAMES}


def ego_distance_m(log: EpisodeLog) -> float:
    """Path length (m) driven by the ego's rear axle (sum of step displacements, NaN rows skipped)."""
    xy = np.asarray(log.ego, dtype=float)[:, [X, Y]]
    xy = xy[~np.isnan(xy).any(axis=1)]
    if len(xy) < 2:
        return 0.0
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def miles(log: EpisodeLog) -> float:
    """Path length driven, in statute miles (1 mi = 1609.344 m)."""
    return ego_distance_m(log) / METERS_PER_MILE


def summary_row(log: EpisodeLog, results: dict[str, EventResult] | None = None) -> dict[str, object]:
    """One results row for :func:`sncosim.metrics.rates.event_rates`.

    Keys: scene_id, planner, seed, distance_m, miles, then per event ``<name>`` (bool),
    ``<name>_time`` (s or NaN), ``<name>_value`` and ``<name>_other``.
    """
    results = evaluate_all(log) if results is None else results
    row: dict[str, object] = {
        "scene_id": log.scene_id,
        "planner": log.planner,
        "seed": log.seed,
        "distance_m": ego_distance_m(log),
        "miles": miles(log),
    }
    for name, r in results.items():
        row[name] = bool(r.fired)
        row[f"{name}_time"] = math.nan if r.first_time is None else r.first_time
        row[f"{name}_value"] = r.value
        row[f"{name}_other"] = r.other
    return row
