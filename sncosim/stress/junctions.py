"""The ego's approaches through a network's signalized junctions, read from the RoadMap.

An approach is (junction, incoming edge, direction): the ego comes in on the edge and goes
straight, left or right (the connection's ``dir``: s, l/L, r/R; turnarounds are skipped). Its
route is extended upstream to at least ``min_approach_m`` before the stop line and downstream to
at least ``min_exit_m`` after the junction: upstream only straight on (preferring edges that do not
pass another signal, so the free-flow arrival estimate holds), downstream preferring straight on. The lane sequence the
harness will drive (``roadmap.route_lane_sequence``) fixes the ego's lane at the stop line and so
its signal link index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.geometry import interpolate_polyline, polyline_arclength
from sncosim.roadmap import JOINT_TOLERANCE_M, RoadMap, RouteError, route_lane_sequence
from sncosim.types import VehicleParams

__all__ = ["DIRECTIONS", "Approach", "approaches", "free_flow_time", "signalized_junctions", "tightest_turn"]

DIRECTIONS = {"s": "straight", "l": "left", "L": "left", "r": "right", "R": "right"}
MIN_APPROACH_M = 120.0  # m of road before the stop line: the 3 s lead-in and 1 s of history fit before it
MAX_APPROACH_M = 400.0  # m: beyond this the arrival comes too late in a 25 s scene
MIN_EXIT_M = 100.0  # m of road after the junction (the ego leaves it before the scene ends)
# m/s^2: the mean deceleration with which SUMO's ego driver (EIDM, sncosim/data/ego_vtype.add.xml)
# slows for a turn's lower internal-lane speed; fitted on a dev network (netgenerate grid seed 7,
# junction B1: right turns from 13.9 to 8.33 m/s arrived 1.1-1.4 s after the plain free-flow time)
TURN_DECEL_MPS2 = 1.0
# s of free-flow driving from insertion to the stop line: the 3 s lead-in (runner.episode.LEAD_IN_S)
# plus 3 s in which the planner under test drives up to the junction
MIN_ARRIVAL_S = 6.0
# the ego's size and turning circle (sncosim/data/ego_vtype.add.xml): an approach whose lanes turn
# tighter than it can over its own length is skipped (tightest_turn)
EGO = VehicleParams()
TURN_SAMPLE_M = 0.5  # m between the points tightest_turn samples along the lanes


@dataclass(frozen=True)
class Approach:
    """One way through a signalized junction, with the route the ego drives.

    ``approach_m``: m from the start of the route to the stop line; ``arrival_s``: the ego's
    free-flow time (s) from its insertion to the stop line; ``link_index`` of ``tls_id``."""

    junction: str
    tls_id: str
    in_edge: str
    out_edge: str
    direction: str  # straight | left | right
    link_index: int
    route: tuple[str, ...]
    approach_m: float
    arrival_s: float
    upstream_signals: int = 0  # signalized junctions the route passes before this one (they may delay it)
    stop_lane: str = ""  # the ego's lane at the stop line

    @property
    def name(self) -> str:
        return f"{self.junction} {self.in_edge} {self.direction}"


def signalized_junctions(roadmap: RoadMap) -> list[str]:
    """Ids of junctions with at least one signal-controlled car connection, sorted."""
    out = set()
    for edge, node in roadmap.edge_to_node.items():
        for lid in roadmap.edge_lanes.get(edge, ()):
            if roadmap.lanes[lid].allows_car and any(c.tls_id for c in roadmap.connections.get(lid, ())):
                out.add(node)
    return sorted(out)


def _car_lanes(roadmap: RoadMap, edge: str) -> list[str]:
    return [lid for lid in roadmap.edge_lanes.get(edge, ()) if roadmap.lanes[lid].allows_car]


def _moves(roadmap: RoadMap, edge: str) -> dict[str, str]:
    """next edge -> direction letter of the car connections out of ``edge`` (no turnarounds)."""
    out: dict[str, str] = {}
    for lid in _car_lanes(roadmap, edge):
        for c in roadmap.connections.get(lid, ()):
            to = roadmap.lanes[c.to_lane]
            if c.direction in DIRECTIONS and to.allows_car and not to.is_internal:
                out.setdefault(to.edge_id, c.direction)
    return out


def _edge_length(roadmap: RoadMap, edge: str) -> float:
    return roadmap.lanes[roadmap.edge_lanes[edge][0]].length


def _signalized_edge(roadmap: RoadMap, edge: str) -> bool:
    return any(c.tls_id for lid in _car_lanes(roadmap, edge) for c in roadmap.connections.get(lid, ()))


def _predecessors(roadmap: RoadMap) -> dict[str, list[tuple[str, str]]]:
    prev: dict[str, list[tuple[str, str]]] = {}
    for e in roadmap.edge_to_node:
        for nxt, d in _moves(roadmap, e).items():
            prev.setdefault(nxt, []).append((e, d))
    return prev


def _rank(direction: str) -> int:
    return 0 if direction == "s" else 1


def free_flow_time(roadmap: RoadMap, lane_seq: list[str] | tuple[str, ...], upto: int) -> tuple[float, float]:
    """(m, s) from the start of ``lane_seq`` to the end of its lane ``upto`` at each lane's speed
    limit. A lane change (two lanes of one edge in a row) counts the edge once."""
    dist = time = 0.0
    for i in range(upto + 1):
        lane = roadmap.lanes[lane_seq[i]]
        if i + 1 <= upto and roadmap.lanes[lane_seq[i + 1]].edge_id == lane.edge_id:
            continue
        dist += lane.length
        time += lane.length / max(lane.speed_limit, 1.0)
    return dist, time


def turn_slowdown_s(roadmap: RoadMap, lane_seq: list[str] | tuple[str, ...], k: int,
                    decel: float = TURN_DECEL_MPS2) -> float:
    """Extra time (s) to slow at ``decel`` from lane ``k``'s speed to the lowest speed of the
    junction lanes after it, against driving that stretch at full speed: (v - v_turn)^2 / (2 decel v)."""
    v = roadmap.lanes[lane_seq[k]].speed_limit
    i = k + 1
    turn = []
    while i < len(lane_seq) and roadmap.lanes[lane_seq[i]].is_internal:
        turn.append(roadmap.lanes[lane_seq[i]].speed_limit)
        i += 1
    if not turn or min(turn) >= v or v <= 0:
        return 0.0
    return (v - min(turn)) ** 2 / (2.0 * decel * v)


def approaches(roadmap: RoadMap, junctions: list[str] | None = None, *, min_approach_m: float = MIN_APPROACH_M,
               max_approach_m: float = MAX_APPROACH_M, min_exit_m: float = MIN_EXIT_M) -> list[Approach]:
    """Every (junction, incoming edge, direction) of the signalized ``junctions`` (default: all)
    with a drivable route; one per direction (the straightest exit). Sorted by junction, edge,
    direction."""
    wanted = signalized_junctions(roadmap) if junctions is None else list(junctions)
    prev = _predecessors(roadmap)
    out: list[Approach] = []
    for node in wanted:
        incoming = sorted(e for e, n in roadmap.edge_to_node.items() if n == node and _car_lanes(roadmap, e))
        for in_edge in incoming:
            by_dir: dict[str, str] = {}
            for nxt, d in sorted(_moves(roadmap, in_edge).items()):
                by_dir.setdefault(DIRECTIONS[d], nxt)
            for direction, out_edge in sorted(by_dir.items()):
                a = _approach(roadmap, prev, node, in_edge, out_edge, direction, min_approach_m, max_approach_m,
                              min_exit_m)
                if a is not None:
                    out.append(a)
    return out


def _approach(roadmap, prev, node, in_edge, out_edge, direction, min_approach_m, max_approach_m,
              min_exit_m) -> Approach | None:
    route = [in_edge, out_edge]
    length = _edge_length(roadmap, in_edge)
    speed = max(roadmap.lanes[_car_lanes(roadmap, in_edge)[0]].speed_limit, 1.0)
    # upstream: straight first, unsignalized first, then by id
    while length < max(min_approach_m, MIN_ARRIVAL_S * speed):
        # straight on only: the ego is inserted at full speed, and a turn upstream would slow it
        # (and tight turns of imported networks put SUMO's own driver on the kerb)
        cands = sorted((p for p in prev.get(route[0], []) if p[0] not in route and p[1] == "s"),
                       key=lambda p: (_signalized_edge(roadmap, p[0]), p[0]))
        if not cands:
            break
        route.insert(0, cands[0][0])
        length += _edge_length(roadmap, cands[0][0])
    length = _edge_length(roadmap, out_edge)
    while length < min_exit_m:
        cands = sorted((n for n in _moves(roadmap, route[-1]).items() if n[0] not in route),
                       key=lambda n: (_rank(n[1]), n[0]))
        if not cands:
            break
        route.append(cands[0][0])
        length += _edge_length(roadmap, cands[0][0])
    try:
        seq = route_lane_sequence(roadmap, tuple(route))
    except RouteError:
        return None
    k = max(i for i, lid in enumerate(seq) if roadmap.lanes[lid].edge_id == in_edge)
    lane = seq[k]
    conn = [c for c in roadmap.connections.get(lane, ()) if roadmap.lanes[c.to_lane].edge_id == out_edge]
    if not conn or not conn[0].tls_id or conn[0].link_index < 0:
        return None
    if tightest_turn(roadmap, seq, EGO.length) > EGO.max_curvature:
        return None  # no car of the ego's size follows these lanes: every planner would leave the road
    approach_m, arrival_s = free_flow_time(roadmap, seq, k)
    arrival_s += turn_slowdown_s(roadmap, seq, k)
    if approach_m < min_approach_m or approach_m > max_approach_m or arrival_s < MIN_ARRIVAL_S:
        return None
    return Approach(junction=node, tls_id=conn[0].tls_id, in_edge=in_edge, out_edge=out_edge, direction=direction,
                    link_index=conn[0].link_index, route=tuple(route), approach_m=approach_m, arrival_s=arrival_s,
                    upstream_signals=sum(_signalized_edge(roadmap, e) for e in route[:route.index(in_edge)]),
                    stop_lane=lane)


def tightest_turn(roadmap: RoadMap, lanes: list[str], window_m: float) -> float:
    """1/m: the largest heading change over any ``window_m`` of the lanes' centre lines, divided by
    ``window_m`` (the mean curvature a car that long needs there). Lanes are chained where one starts
    at the end of the one before (within JOINT_TOLERANCE_M); a lane change between them starts a new
    chain. s30, Monaco (OpenStreetMap): 24 of the 80 stress approaches turned at up to 0.39 1/m over 4.8 m (netconvert
    cannot fit its 8 m kerb radius into the tight junctions), beyond the ego's 0.197 (a 5.1 m turning
    circle): the base planners drove over the kerb there and the layer, whose every plan was then
    infeasible, stopped in the junction."""
    chains: list[list[np.ndarray]] = []
    for lid in lanes:
        line = roadmap.lanes[lid].centerline
        if chains and float(np.hypot(*(chains[-1][-1][-1] - line[0]))) <= JOINT_TOLERANCE_M:
            chains[-1].append(line)
        else:
            chains.append([line])
    worst = 0.0
    n = max(int(round(window_m / TURN_SAMPLE_M)), 1)
    for chain in chains:
        pts = np.concatenate(chain)
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        pts = pts[keep]
        if len(pts) < 2:
            continue
        arc = polyline_arclength(pts)
        xy, _ = interpolate_polyline(pts, arc, np.arange(0.0, arc[-1], TURN_SAMPLE_M))
        heading = np.unwrap(np.arctan2(*np.diff(xy, axis=0).T[::-1]))
        if len(heading) > n:
            worst = max(worst, float(np.abs(heading[n:] - heading[:-n]).max()) / window_m)
    return worst
