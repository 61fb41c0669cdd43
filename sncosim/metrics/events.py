"""The paper's five closed-loop events (Vitelli et al. 2022, SafetyNet, section IV-B "Metrics").

Every event is a pure function ``fn(log: EpisodeLog) -> EventResult``, registered by name in
:mod:`sncosim.metrics.registry` (the runner scores through it); the geometry they measure
(boxes, kerb clearance, TTC / headway, route projection) is in :mod:`sncosim.metrics.footprints`
and the paper's thresholds in :mod:`sncosim.paper`. Nothing here imports libsumo. Conventions
follow :mod:`sncosim.types`: ego pose = rear-axle centre, agent pose = box centre, theta CCW
from +x, SI units.

The paper's wording (IV-B), from which each threshold comes:

1. *Collisions*: "the simulated SDV is < 5cm from the road boundaries, static obstacles, or agents."
2. *Close-calls*: "no collision, but either gets within 25cm of another agent, has a
   time-to-collision < 1.5s, or has a time headway to another agent < 1s."
3. *Discomfort braking*: "the simulated SDV's jerk drops below -5 m/s^3."
4. *Passiveness*: "travels slower than its behavior in the dataset by < -5m/s and it is spatially
   behind its dataset position."
5. *Off road events*: "deviates from the dataset route center line by > 10m."

``collision`` is split by what the ego touched (``collision_agent``, ``collision_static``,
``collision_kerb``; ``collision`` is their union, the paper's row) plus ``collision_at_fault``
(nuPlan's rule). Definitions precise enough to recompute: docs/results.md "Event definitions".

Each event is binary per episode ("scene"); ``first_time`` is the simulation time (s) of the first
step at which it holds and ``value`` is the worst measured quantity over the episode (see each
function). Rates per 1,000 miles are in :mod:`sncosim.metrics.rates`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from sncosim.geometry import wrap_angle
from sncosim.metrics.footprints import (
    agent_distances,
    agent_footprints,
    ego_footprints,
    min_agent_distance,
    road_boundary_clearance,
    route_arclength,
    route_lane_distance,
    step_encounters,
)
from sncosim.paper import (
    CLOSE_CALL_DISTANCE_M,
    CLOSE_CALL_HEADWAY_S,
    CLOSE_CALL_TTC_S,
    COLLISION_DISTANCE_M,
    DISCOMFORT_JERK,
    OFF_ROUTE_DISTANCE_M,
    PASSIVE_SPEED_DELTA,
)
from sncosim.types import JERK, THETA, EpisodeLog, V, X, Y

# Choices of this harness / nuPlan's, not the paper's:
STATIC_SPEED_MPS = 0.1  # m/s: an agent below this at every logged step is a static obstacle
# nuplan-devkit nuplan/planning/metrics/evaluation_metrics/common/no_ego_at_fault_collisions.py:
AT_FAULT_STOPPED_SPEED_MPS = 5e-2  # m/s: stopped_speed_threshold
AT_FAULT_BEHIND_ANGLE_RAD = math.radians(150.0)  # is_agent_behind(..., angle_tolerance=150 deg)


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


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _time(log: EpisodeLog, k: int | None) -> float | None:
    return None if k is None else float(log.times[k])


# --------------------------------------------------------------------------------------------
# 1. Collision, split by what the ego touched
# --------------------------------------------------------------------------------------------
def _static_rows(log: EpisodeLog) -> np.ndarray:
    """Agent rows (M,) of agents that never moved in the episode (max speed < STATIC_SPEED_MPS)."""
    ag = log.agents
    if len(ag.step) == 0:
        return np.zeros(0, dtype=bool)
    ids = np.asarray(ag.id, dtype=object)
    uniq, inv = np.unique(ids.astype(str), return_inverse=True)
    vmax = np.full(len(uniq), -np.inf)
    np.maximum.at(vmax, inv, np.abs(np.asarray(ag.v, dtype=float)))
    return (vmax < STATIC_SPEED_MPS)[inv]


def _nearest(log: EpisodeLog, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step: distance (N,) to the nearest agent box among ``rows`` (inf if none) and its id."""
    n = len(log.times)
    d = np.full(n, np.inf)
    who = np.full(n, "", dtype=object)
    if not rows.any():
        return d, who
    dist = agent_distances(log)
    step = np.asarray(log.agents.step, dtype=int)
    idx = np.flatnonzero(rows)
    order = idx[np.lexsort((dist[idx], step[idx]))]
    first = order[np.r_[True, step[order][1:] != step[order][:-1]]]
    d[step[first]] = dist[first]
    who[step[first]] = np.asarray(log.agents.id, dtype=object)[first]
    return d, who


def _contact_event(log: EpisodeLog, d: np.ndarray, who: np.ndarray, what: str) -> EventResult:
    n = len(log.times)
    value = float(d.min()) if n else math.inf
    k = _first(d < COLLISION_DISTANCE_M)
    if k is None:
        return EventResult(False, None, value, f"no {what} collision (min clearance {value:.3f} m)")
    other = str(who[k])
    return EventResult(True, _time(log, k), value,
                       f"{what} {other} at t={log.times[k]:.2f} s, clearance {d[k]:.3f} m (worst {value:.3f} m)", other)


def collision_agent(log: EpisodeLog) -> EventResult:
    """Ego box < COLLISION_DISTANCE_M (5 cm, paper) from the box of an agent that moved in the
    episode (vehicles and pedestrians; shapely distance at the same step, 0 when overlapping).

    ``value``: the smallest distance (m); ``other``: the agent id at the first step.
    """
    static = _static_rows(log)
    d, who = _nearest(log, ~static)
    return _contact_event(log, d, who, "agent")


def collision_static(log: EpisodeLog) -> EventResult:
    """As :func:`collision_agent`, with the paper's *static obstacles*: agents that never moved
    in the episode (max speed below STATIC_SPEED_MPS at every logged step: parked or stopped
    vehicles, standing pedestrians)."""
    d, who = _nearest(log, _static_rows(log))
    return _contact_event(log, d, who, "static obstacle")


def collision_kerb(log: EpisodeLog) -> EventResult:
    """Ego footprint < COLLISION_DISTANCE_M (5 cm, paper) from the road boundary.

    The boundary is that of ``log.drivable_area`` with no tolerance: the road surface that
    SUMO's own drivers stay on (lanes, junction shapes and the turning envelopes they sweep:
    :func:`sncosim.roadmap.drivable_area`, measured on every shipped network, docs/results.md).
    Skipped (never fires, value inf) without a drivable area. ``value``: the smallest signed
    clearance (m): negative = minus the true penetration depth past the boundary
    (:func:`sncosim.metrics.footprints.road_boundary_clearance`).
    """
    n = len(log.times)
    d = road_boundary_clearance(log)
    if d is None:
        d = np.full(n, np.inf)
    return _contact_event(log, d, np.full(n, "road_boundary", dtype=object), "road boundary (kerb):")


def collision(log: EpisodeLog) -> EventResult:
    """The paper's collision: "the simulated SDV is < 5cm from the road boundaries, static
    obstacles, or agents" = :func:`collision_agent` or :func:`collision_static` or
    :func:`collision_kerb`, whichever fires first.

    ``value``: the smallest clearance over the three (m); ``other``: the agent id, or
    ``'road_boundary'``, of the first contact; ``detail`` names its kind.
    """
    parts = (collision_agent(log), collision_static(log), collision_kerb(log))
    value = min((p.value for p in parts), default=math.inf)
    fired = [p for p in parts if p.fired]
    if not fired:
        return EventResult(False, None, value, f"no collision (min clearance {value:.3f} m)")
    first = min(fired, key=lambda p: p.first_time)
    return EventResult(True, first.first_time, value, first.detail, first.other)


def _collision_type(log: EpisodeLog, k: int, row: int) -> str:
    """nuPlan's collision type of the ego's contact with agent row ``row`` at step ``k``."""
    ego = np.asarray(log.ego, dtype=float)[k]
    ag = log.agents
    if ego[V] <= AT_FAULT_STOPPED_SPEED_MPS:
        return "stopped_ego"
    if abs(float(ag.v[row])) <= AT_FAULT_STOPPED_SPEED_MPS:
        return "stopped_track"
    bearing = math.atan2(float(ag.y[row]) - ego[Y], float(ag.x[row]) - ego[X]) - ego[THETA]
    if abs(float(wrap_angle(bearing))) > AT_FAULT_BEHIND_ANGLE_RAD:
        return "active_rear"
    box = ego_footprints(log)[k]
    c = shapely.get_coordinates(box)
    front = shapely.LineString(c[[0, 3]])  # geometry.box_corners: 0 front-left, 3 front-right
    agent_box = agent_footprints(log)[row]
    if shapely.intersects(front, agent_box) or shapely.distance(front, agent_box) < COLLISION_DISTANCE_M:
        return "active_front"
    return "active_lateral"


AT_FAULT_TYPES = ("stopped_track", "active_front", "active_lateral")  # nuPlan's at-fault types (lateral: see below)


def collision_at_fault(log: EpisodeLog) -> EventResult:
    """A collision the ego caused, by nuPlan's at-fault rule (nuplan-devkit,
    ``no_ego_at_fault_collisions``): each new contact with an agent (first step of each run of
    steps < COLLISION_DISTANCE_M, per agent) is typed in nuPlan's order: *stopped_ego* (ego speed
    <= AT_FAULT_STOPPED_SPEED_MPS), *stopped_track* (the agent's speed <= that), *active_rear*
    (the agent's centre lies more than AT_FAULT_BEHIND_ANGLE_RAD off the ego's heading, seen from
    its rear axle: the ego is rear-ended), *active_front* (the ego's front edge touches the
    agent), else *active_lateral*. At fault: stopped_track, active_front and active_lateral
    (nuPlan excuses a lateral contact when the ego keeps to one lane and the drivable area; the
    log has no lane occupancy, so it is counted: conservative). A kerb collision is always the
    ego's fault. ``value``: the number of at-fault contacts; ``detail`` lists every contact.
    """
    ag = log.agents
    n = len(log.times)
    contacts: list[tuple[int, str, str]] = []  # (step, agent id, type)
    if len(ag.step) and n:
        dist = agent_distances(log)
        touch = dist < COLLISION_DISTANCE_M
        step = np.asarray(ag.step, dtype=int)
        ids = np.asarray(ag.id, dtype=object).astype(str)
        rows = np.flatnonzero(touch)
        rows = rows[np.lexsort((step[rows], ids[rows]))]
        prev_id, prev_step = None, -2
        for r in rows:
            if ids[r] != prev_id or step[r] != prev_step + 1:
                contacts.append((int(step[r]), ids[r], _collision_type(log, int(step[r]), int(r))))
            prev_id, prev_step = ids[r], int(step[r])
    kerb = collision_kerb(log)
    if kerb.fired:
        contacts.append((int(np.searchsorted(log.times, kerb.first_time)), "road_boundary", "kerb"))
    contacts.sort()
    fault = [c for c in contacts if c[2] in AT_FAULT_TYPES or c[2] == "kerb"]
    listing = ", ".join(f"{who} {kind} t={log.times[k]:.2f} s" for k, who, kind in contacts)
    if not fault:
        return EventResult(False, None, 0.0, f"no at-fault collision ({listing or 'no contact'})")
    k, who, _ = fault[0]
    return EventResult(True, _time(log, k), float(len(fault)), f"at fault: {listing}", who)


# --------------------------------------------------------------------------------------------
# 2. Close call
# --------------------------------------------------------------------------------------------
def close_call(log: EpisodeLog) -> EventResult:
    """No collision in the episode, but (a) within CLOSE_CALL_DISTANCE_M (25 cm) of an agent box,
    (b) TTC < CLOSE_CALL_TTC_S (1.5 s) or (c) time headway < CLOSE_CALL_HEADWAY_S (1 s).

    "no collision" is read at the episode level (the paper's events are binary per scene and it
    lists close calls as the no-collision case): an episode with a collision never counts a close
    call; ``detail`` then says the close call was suppressed. TTC and headway are SUMO's SSM
    device's (:func:`sncosim.metrics.footprints.agent_encounters`): TTC over following, oncoming
    and crossing / merging encounters with vehicles, headway (TGAP) to the leader only. The road
    boundary plays no part (the paper says "another agent").

    ``value``: the minimum TTC over the episode (s, inf if never on a collision course);
    ``detail`` also gives the minimum distance and headway and the TTC's encounter kind;
    ``other``: the agent involved at the first firing step.
    """
    d, who = min_agent_distance(log)
    enc = step_encounters(log)
    ttc, headway = enc.ttc, enc.headway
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
    if fast[k]:
        causes[causes.index("ttc")] = f"ttc ({enc.ttc_kind[k]})"
    other = str(who[k]) if near[k] else str(enc.ttc_partner[k]) if fast[k] else str(enc.leader[k])
    return EventResult(
        True, _time(log, k), value, f"{'+'.join(causes)} at t={log.times[k]:.2f} s with {other} ({stats})", other
    )


# --------------------------------------------------------------------------------------------
# 3. Discomfort braking
# --------------------------------------------------------------------------------------------
def discomfort_braking(log: EpisodeLog) -> EventResult:
    """Ego jerk below DISCOMFORT_JERK (-5 m/s^3, paper).

    Uses the logged JERK column of ``log.ego`` as is: for a planner-driven ego it is the mean jerk
    of the vehicle model's executed acceleration over each step, (a_k - a_{k-1}) / dt, which the
    model keeps within VehicleParams.max_jerk (sncosim.control.step_vehicle); for the SUMO-driven
    expert it is the same finite difference of SUMO's acceleration. NaN entries are ignored.
    ``value``: the minimum jerk (m/s^3).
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
    """Ego rear axle farther than OFF_ROUTE_DISTANCE_M (10 m, paper) from its route.

    The paper says "the dataset route center line"; a route's centre line here is any lane of it:
    the distance is to the nearest centre line of a car lane of a route edge or a junction lane
    between route edges (``log.route_lanes``, :func:`sncosim.metrics.footprints.route_lane_distance`),
    so changing lanes on the route is not a deviation. ``value``: the largest distance (m).
    """
    ego = np.asarray(log.ego, dtype=float)
    if len(ego) == 0:
        return EventResult(False, None, 0.0, "empty episode")
    dist = route_lane_distance(log, ego[:, [X, Y]])
    value = float(dist.max())
    k = _first(dist > OFF_ROUTE_DISTANCE_M)
    if k is None:
        return EventResult(False, None, value, f"on route (max deviation {value:.2f} m)")
    return EventResult(
        True, _time(log, k), value, f"{dist[k]:.2f} m from the route's lanes at t={log.times[k]:.2f} s"
    )
