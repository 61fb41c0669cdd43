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

Each event is binary per episode ("scene"); ``first_time`` is the simulation time (s) of the first
step at which it holds and ``value`` is the worst measured quantity over the episode (see each
function). Rates per 1,000 miles are in :mod:`sncosim.metrics.rates`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.metrics.footprints import (
    min_agent_distance,
    path_encounters,
    road_boundary_clearance,
    route_arclength,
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
from sncosim.types import JERK, EpisodeLog, V, X, Y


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
    footprints.CURB_TOLERANCE_M = 0.5 m, and the event fires when the footprint comes within 5 cm of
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
def close_call(log: EpisodeLog) -> EventResult:
    """No collision in the episode, but (a) within CLOSE_CALL_DISTANCE_M (25 cm) of an agent box,
    (b) TTC < CLOSE_CALL_TTC_S (1.5 s) or (c) headway < CLOSE_CALL_HEADWAY_S (1 s) to a leader.

    "no collision" is read at the episode level (the paper's events are binary per scene and it
    lists close calls as the no-collision case): an episode with a collision never counts a close
    call; ``detail`` then says the close call was suppressed. TTC and headway: see
    :func:`sncosim.metrics.footprints.ttc_and_headway`. The road boundary plays no part (the
    paper says "another agent").

    ``value``: the minimum TTC over the episode (s, inf if never closing in on anything);
    ``detail`` also gives the minimum distance and headway; ``other``: the agent involved at the
    first firing step.
    """
    d, who = min_agent_distance(log)
    ttc, headway, leader, partner = path_encounters(log)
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
