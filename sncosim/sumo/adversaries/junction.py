"""Where the ego meets the junction an adversary acts at: lane paths through the junction and the
ego's position along its own (libsumo reads only; the geometry comes from the RoadMap)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.geometry import polyline_arclength
from sncosim.roadmap import RoadMap
from sncosim.sumo import ego as ego_mod
from sncosim.sumo.adversaries import logic


@dataclass(frozen=True)
class LanePath:
    """One connection through a junction as a chain of lanes: the incoming lane, its internal
    lanes, the outgoing lane. Arc length ``s`` (m) is 0 at the stop line (negative before it)."""

    lanes: tuple[str, ...]
    starts: tuple[float, ...]  # s (m) where each lane starts
    lengths: tuple[float, ...]  # m, each lane's length as SUMO positions it
    line: np.ndarray  # (N, 2) centre line from the in-lane's start to the out-lane's end
    line_s0: float  # s of line[0] (minus the in-lane's geometric length)
    tls_id: str = ""
    link_index: int = -1
    direction: str = ""  # s l r t L R (Connection.direction)

    @property
    def in_lane(self) -> str:
        return self.lanes[0]

    @property
    def out_lane(self) -> str:
        return self.lanes[-1]

    @property
    def junction_length(self) -> float:
        """m of internal lanes between the stop line and the out-lane."""
        return self.starts[-1]

    def s_of(self, lane: str, pos: float) -> float | None:
        """s of lane position ``pos`` (m) on ``lane``; None when the lane is not on the path."""
        try:
            k = self.lanes.index(lane)
        except ValueError:
            return None
        return self.starts[k] + pos

    def heading_at_line(self) -> float:
        """rad: direction of travel where the in-lane meets the stop line."""
        return logic.point_at(self.line, -self.line_s0 - 0.5)[2]


def lane_path(roadmap: RoadMap, in_lane: str, via: str, out_lane: str, tls_id: str = "",
              link_index: int = -1) -> LanePath:
    """The LanePath of the connection ``in_lane`` -> ``out_lane`` through ``via`` (split internal lanes followed)."""
    chain = [via] if via else []
    while chain and chain[-1].startswith(":") and len(chain) < 8:
        nxt = roadmap.successors.get(chain[-1], ())
        if out_lane in nxt or not nxt:
            break
        internal = [n for n in nxt if n.startswith(":")]
        if not internal:
            break
        chain.append(internal[0])
    lanes = (in_lane, *chain, out_lane)
    lengths = tuple(float(roadmap.lanes[lid].length) for lid in lanes)
    starts = [-lengths[0]]
    for ln in lengths[:-1]:
        starts.append(starts[-1] + ln)
    pts = [roadmap.lanes[lid].centerline for lid in lanes]
    line = np.concatenate([p if k == 0 else p[1:] if np.allclose(p[0], pts[k - 1][-1]) else p
                           for k, p in enumerate(pts)])
    geo_in = float(polyline_arclength(pts[0])[-1])
    direction = next((c.direction for c in roadmap.connections.get(in_lane, ()) if c.via == via), "")
    return LanePath(lanes=lanes, starts=tuple(starts), lengths=lengths, line=line, line_s0=-geo_in,
                    tls_id=tls_id, link_index=link_index, direction=direction)


def network_foe_paths(roadmap: RoadMap, ego: LanePath) -> list[LanePath]:
    """JunctionTracker.foe_paths from the network file alone: every car connection of the ego's
    signal (``ego.tls_id``) that does not start on the ego's edge (the scene generator's check)."""
    ego_edge = roadmap.lanes[ego.in_lane].edge_id
    out = []
    for from_lane, cs in roadmap.connections.items():
        lane = roadmap.lanes.get(from_lane)
        if lane is None or lane.edge_id == ego_edge or not lane.allows_car or lane.is_internal:
            continue
        for c in cs:
            if c.tls_id == ego.tls_id and c.link_index >= 0 and c.to_lane in roadmap.lanes \
                    and roadmap.lanes[c.to_lane].allows_car:
                out.append(lane_path(roadmap, from_lane, c.via, c.to_lane, c.tls_id, c.link_index))
    return sorted(out, key=lambda p: p.link_index)


def conflict(ego: LanePath, foe: LanePath) -> tuple[float, float] | None:
    """(s along the ego's path, s along the foe's) of the first point where the foe's path through
    the junction meets the ego's, past both stop lines; None when they do not meet."""
    hit = logic.path_crossing(ego.line, foe.line, min_s_b=-foe.line_s0 + 0.5)
    if hit is None:
        return None
    s_ego, s_foe = hit[0] + ego.line_s0, hit[1] + foe.line_s0
    if s_ego < -0.5:
        return None
    return s_ego, s_foe


def angle_between(a: float, b: float) -> float:
    """Absolute difference of two headings (rad), in [0, pi]."""
    return abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


@dataclass(frozen=True)
class EgoView:
    """The ego as the adversaries see it at one step: time (s), lane and front-bumper position
    (m), speed (m/s); ``s`` its front bumper along its path through the junction (None off it)."""

    time: float
    lane: str
    lane_pos: float
    lane_index: int
    edge: str
    speed: float
    accel: float
    route: tuple[str, ...]
    route_index: int
    path: LanePath | None
    s: float | None

    def tta(self, s_point: float) -> float:
        """s until the ego's front bumper reaches path arc length ``s_point`` at its current speed."""
        if self.s is None:
            return math.inf
        return logic.time_to_arrival(s_point - self.s, self.speed)


class JunctionTracker:
    """Finds the ego's connection through its next signalized junction (or the one named) once and
    follows the ego along it; tls link lists cached."""

    def __init__(self, roadmap: RoadMap, junction: str = "") -> None:
        self.roadmap, self.junction = roadmap, junction
        self.path: LanePath | None = None
        self._links: dict[str, list] = {}

    def links(self, tls: str) -> list:
        """Per link index of ``tls``: (in lane, out lane, via lane) or None."""
        import libsumo as ls

        if tls not in self._links:
            self._links[tls] = [tuple(lk[0]) if lk else None for lk in ls.trafficlight.getControlledLinks(tls)]
        return self._links[tls]

    def read(self) -> EgoView | None:
        """The ego's view now; None when the ego is not in the network."""
        import libsumo as ls

        eid = ego_mod.EGO_ID
        if eid not in ls.vehicle.getIDList():
            return None
        lane = ls.vehicle.getLaneID(eid)
        pos = float(ls.vehicle.getLanePosition(eid))
        if self.path is None:
            for tls, idx, _dist, _state in ls.vehicle.getNextTLS(eid):
                link = self.links(tls)[idx] if idx < len(self.links(tls)) else None
                if link is None or link[0] not in self.roadmap.lanes:
                    continue
                node = self.roadmap.edge_to_node.get(self.roadmap.lanes[link[0]].edge_id, "")
                if not self.junction or node == self.junction:
                    self.path = lane_path(self.roadmap, link[0], link[2], link[1], tls, idx)
                    break
        s = None
        if self.path is not None:
            s = self.path.s_of(lane, pos)
            if s is None:
                for tls, idx, dist, _state in ls.vehicle.getNextTLS(eid):
                    if tls == self.path.tls_id and idx == self.path.link_index:
                        s = -float(dist)
                        break
        return EgoView(time=float(ls.simulation.getTime()), lane=lane, lane_pos=pos,
                       lane_index=int(ls.vehicle.getLaneIndex(eid)), edge=ls.vehicle.getRoadID(eid),
                       speed=float(ls.vehicle.getSpeed(eid)), accel=float(ls.vehicle.getAcceleration(eid)),
                       route=tuple(ls.vehicle.getRoute(eid)), route_index=int(ls.vehicle.getRouteIndex(eid)),
                       path=self.path, s=s)

    def foe_paths(self) -> list[LanePath]:
        """Every car connection of the ego's signal that does not start on the ego's edge."""
        if self.path is None:
            return []
        ego_edge = self.roadmap.lanes[self.path.in_lane].edge_id
        out = []
        for idx, link in enumerate(self.links(self.path.tls_id)):
            if link is None or link[0] not in self.roadmap.lanes or link[1] not in self.roadmap.lanes:
                continue
            lg = self.roadmap.lanes[link[0]]
            if lg.edge_id == ego_edge or not lg.allows_car or lg.is_internal:
                continue
            out.append(lane_path(self.roadmap, link[0], link[2], link[1], self.path.tls_id, idx))
        return out

    def green_left_s(self, tls: str, index: int) -> float:
        """s until link ``index`` of ``tls`` stops being green (G/g) in its current program; 0 when
        it is not green now, inf when it never changes."""
        import libsumo as ls

        if self.signal(tls, index) not in "Gg":
            return 0.0
        phases = ls.trafficlight.getAllProgramLogics(tls)[0].phases
        k = ls.trafficlight.getPhase(tls)
        left = ls.trafficlight.getNextSwitch(tls) - ls.simulation.getTime()
        for n in range(1, len(phases)):
            ph = phases[(k + n) % len(phases)]
            if ph.state[index] not in "Gg":
                return left
            left += ph.duration
        return math.inf

    def signal(self, tls: str, index: int) -> str:
        """SUMO's live link letter of ``tls`` link ``index``."""
        import libsumo as ls

        state = ls.trafficlight.getRedYellowGreenState(tls)
        return state[index] if 0 <= index < len(state) else ""
