"""The road map, simulator-neutral: lanes, connections, routes, drivable area, stop lines.

Planners, the fallback and the metrics see the map only through a RoadMap; ``sncosim.sumo.network``
loads one from a SUMO .net.xml. Coordinates are the network's x/y metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from sncosim.geometry import box_corners, interpolate_polyline, polyline_arclength, project_to_polyline
from sncosim.paper import COLLISION_DISTANCE_M
from sncosim.types import Lane, Route, VehicleParams

LANE_CHANGE_LENGTH_M = 30.0  # m over which a route's centre line blends into the next lane
# The road surface the kerb rule is applied to (see road_surface()):
ENVELOPE_VEHICLE = VehicleParams()  # the ego's size (= sncosim/data/ego_vtype.add.xml, 4.8 m x 1.9 m)
ENVELOPE_STEP_M = 0.25  # m between the sampled positions of the swept car
# m the kerb lies outside the swept path at least: the paper's 5 cm (COLLISION_DISTANCE_M) plus
# 1 cm for the sampling (chord scallops < 1 mm at 0.25 m) and the buffer's polygonal arcs
ENVELOPE_MARGIN_M = COLLISION_DISTANCE_M + 0.01
JOINT_TOLERANCE_M = 0.05  # m: a successor starting this close to a lane's end is joined to it (lane_joints)


class RouteError(ValueError):
    """The requested ego route cannot be driven on this network."""


@dataclass(frozen=True)
class Connection:
    """A link from ``from_lane`` to ``to_lane`` through the internal lane ``via`` ('' if none)."""

    from_lane: str
    to_lane: str
    via: str
    tls_id: str
    link_index: int
    direction: str  # s, l, r, t (turnaround), L, R
    state: str  # static link state letter of the network file (M m = s w ... or o for tls)


@dataclass(frozen=True)
class RoadMap:
    """Network geometry for planners, the fallback and the metrics (x/y metres of the network)."""

    path: str
    lanes: dict[str, Lane]
    connections: dict[str, tuple[Connection, ...]]  # by from_lane
    successors: dict[str, tuple[str, ...]]  # lane -> next lanes (internal lanes included)
    drivable_area: object  # shapely geometry: car lanes (internal too) + junction shapes
    crosswalks: dict[str, np.ndarray]  # crossing lane id -> polygon (N, 2)
    junction_shapes: dict[str, np.ndarray]  # junction id -> polygon (N, 2)
    edge_lanes: dict[str, tuple[str, ...]]  # edge id -> lane ids, index 0 = rightmost
    edge_to_node: dict[str, str]  # edge id -> id of the junction it ends at
    edge_from_node: dict[str, str]
    lane_tree: object  # shapely STRtree over car lane centre lines
    lane_tree_ids: tuple[str, ...]
    stop_lines: dict[str, np.ndarray]  # lane id -> (2, 2) end points of the line across its end
    # the road surface for the kerb rule of the metrics (see road_surface()); None: drivable_area
    road_surface: object = None

    def lanes_near(self, x: float, y: float, radius: float) -> list[str]:
        """Ids of car lanes whose centre line passes within ``radius`` m of (x, y)."""
        idx = self.lane_tree.query(shapely.Point(x, y), predicate="dwithin", distance=radius)
        return [self.lane_tree_ids[i] for i in sorted(idx)]

    def route(self, edges: tuple[str, ...] | list[str]) -> Route:
        """The centre line of a drivable lane sequence along ``edges`` (raises RouteError)."""
        return build_route(self, tuple(edges))


def assemble_roadmap(
    path: str,
    lanes: dict[str, Lane],
    connections: dict[str, tuple[Connection, ...]],
    crosswalks: dict[str, np.ndarray],
    junction_shapes: dict[str, np.ndarray],
    road_junctions: tuple[str, ...],
    edge_lanes: dict[str, tuple[str, ...]],
    edge_to_node: dict[str, str],
    edge_from_node: dict[str, str],
) -> RoadMap:
    """A RoadMap from a network's lanes, connections and junctions; derives the lane graph, the
    drivable area (car lanes, then the shapes of ``road_junctions``), the lane index and stop lines."""
    successors = {lane_id: tuple(dict.fromkeys(c.via or c.to_lane for c in cs)) for lane_id, cs in connections.items()}
    tree_ids = tuple(lid for lid, lane in lanes.items() if lane.allows_car and len(lane.centerline) >= 2)
    area = drivable_area(lanes, [junction_shapes[j] for j in road_junctions], successors)
    return RoadMap(
        path=path,
        lanes=lanes,
        connections=connections,
        successors=successors,
        drivable_area=area,
        crosswalks=crosswalks,
        junction_shapes=junction_shapes,
        edge_lanes=edge_lanes,
        edge_to_node=edge_to_node,
        edge_from_node=edge_from_node,
        lane_tree=shapely.STRtree([LineString(lanes[i].centerline) for i in tree_ids]),
        lane_tree_ids=tree_ids,
        stop_lines={lid: stop_line(lane) for lid, lane in lanes.items() if len(lane.centerline) >= 2},
        road_surface=road_surface(area, lanes, connections, successors),
    )


def drivable_area(lanes: dict[str, Lane], junction_polygons: list[np.ndarray],
                  successors: dict[str, tuple[str, ...]] | None = None):
    """The road surface as one prepared shapely geometry: car lanes (internal too, each its
    centre line buffered by half its width), the joints between a lane and each successor that
    starts where it ends (``lane_joints``) and junction polygons (N, 2)."""
    parts = [
        LineString(lane.centerline).buffer(lane.width / 2, cap_style="flat")
        for lane in lanes.values()
        if lane.allows_car and len(lane.centerline) >= 2
    ]
    parts += lane_joints(lanes, successors or {})
    for outline in junction_polygons:
        poly = Polygon(outline)
        if poly.is_valid and poly.area > 0:
            parts.append(poly)
    area = unary_union(parts)
    shapely.prepare(area)
    return area


def lane_joints(lanes: dict[str, Lane], successors: dict[str, tuple[str, ...]]) -> list:
    """Bevel joints between consecutive car lanes: the convex hull of a lane's end cap and its
    successor's start cap, where the successor starts within JOINT_TOLERANCE_M of the lane's end.
    Each lane polygon ends square to its last segment, so where the next one goes on at an angle
    the two leave a wedge open on the outside of the bend. s30, Monaco (development seeds 1, 4, 5):
    a wedge 5 cm wide at the kerb and reaching the lane's centre line, at an internal lane's exit,
    made every plan "off the drivable area" for 4 s and the ego's box touched the "kerb" while on its
    lane's centre (a kerb collision, at fault, for both planners with and without the layer). The
    shipped city networks have such wedges at about 1 seam in 5 (Monaco 212 of 1158, up to 1.3 m²)."""
    joints = []
    for a, nexts in successors.items():
        la = lanes.get(a)
        if la is None or not la.allows_car or len(la.centerline) < 2:
            continue
        for b in nexts:
            lb = lanes.get(b)
            if lb is None or not lb.allows_car or len(lb.centerline) < 2:
                continue
            if float(np.hypot(*(la.centerline[-1] - lb.centerline[0]))) > JOINT_TOLERANCE_M:
                continue
            start = _cap(lb.centerline[0], lb.centerline[1] - lb.centerline[0], lb.width)
            caps = np.concatenate([stop_line(la), start])
            hull = shapely.MultiPoint(caps).convex_hull
            if hull.area > 0:
                joints.append(hull)
    return joints


def _cap(point: np.ndarray, direction: np.ndarray, width: float) -> np.ndarray:
    """(2, 2): the right and left corners of a lane's square end at ``point`` across ``direction``."""
    d = direction / max(float(np.hypot(*direction)), 1e-9)
    n = np.array([-d[1], d[0]]) * width / 2.0
    return np.stack([point - n, point + n])


def turning_envelopes(
    lanes: dict[str, Lane], connections: dict[str, tuple[Connection, ...]], successors: dict[str, tuple[str, ...]],
    vehicle: VehicleParams = ENVELOPE_VEHICLE, step: float = ENVELOPE_STEP_M, within=None, margin: float = 0.0,
) -> list:
    """Per car lane of a normal edge and per car connection through a junction (approach lane's
    last ``length`` m, junction lanes, exit lane's first ``length`` m): the area a car of
    ``vehicle``'s size sweeps when it follows the lanes exactly, placed as SUMO places its
    vehicles (front bumper on the lane centre line, heading from the back position ``length``
    behind it along the lanes to the front, so the box cuts the inside of a curve). Shapely
    polygons, one per path, each widened by ``margin`` (m); with ``within`` (a prepared
    geometry) only the widened boxes not inside it are kept (most are: a car is narrower than its
    lane)."""
    out = []
    length = vehicle.length
    paths = [lane.centerline for lane in lanes.values()
             if lane.allows_car and not lane.is_internal and len(lane.centerline) >= 2]  # lanes of normal edges
    for from_lane, cs in connections.items():
        src_lane = lanes.get(from_lane)
        if src_lane is None or not src_lane.allows_car or src_lane.is_internal:
            continue
        for c in cs:
            dst = lanes.get(c.to_lane)
            if not c.via or dst is None or not dst.allows_car:
                continue
            chain, lane = [], c.via
            while lane and lane in lanes and lanes[lane].is_internal:
                chain.append(lanes[lane].centerline)
                nxt = successors.get(lane, ())
                lane = nxt[0] if nxt else ""
            if not chain:
                continue
            paths.append(np.concatenate([_tail(src_lane.centerline, length), *chain, _head(dst.centerline, length)]))
    for line in paths:
        keep = np.concatenate([[True], np.hypot(*np.diff(line, axis=0).T) > 1e-6])
        line = line[keep]
        if len(line) < 2:
            continue
        s_line = polyline_arclength(line)
        s = np.arange(min(length, s_line[-1]), s_line[-1] + step, step).clip(max=s_line[-1])
        front, _ = interpolate_polyline(line, s_line, s)
        back, _ = interpolate_polyline(line, s_line, s - length)
        heading = np.arctan2(front[:, 1] - back[:, 1], front[:, 0] - back[:, 0])
        cx = front[:, 0] - np.cos(heading) * length / 2.0
        cy = front[:, 1] - np.sin(heading) * length / 2.0
        # the box widened by ``margin`` on every side (= its mitred buffer)
        boxes = shapely.polygons(box_corners(cx, cy, heading, length + 2.0 * margin, vehicle.width + 2.0 * margin))
        if within is not None:
            boxes = boxes[~shapely.contains(within, boxes)]
        if len(boxes):
            out.append(shapely.union_all(boxes))
    return out


def _tail(line: np.ndarray, length: float) -> np.ndarray:
    """The last ``length`` m of a polyline (the whole line when shorter)."""
    s = polyline_arclength(line)
    keep = s >= s[-1] - length
    start, _ = interpolate_polyline(line, s, np.array([max(s[-1] - length, 0.0)]))
    return np.concatenate([start, line[keep]])


def _head(line: np.ndarray, length: float) -> np.ndarray:
    """The first ``length`` m of a polyline (the whole line when shorter)."""
    s = polyline_arclength(line)
    keep = s <= min(length, s[-1])
    end, _ = interpolate_polyline(line, s, np.array([min(length, s[-1])]))
    return np.concatenate([line[keep], end])


CRACK_CLOSING_M = 0.01  # m: slits between adjacent lane polygons narrower than 2 cm are road


def road_surface(
    area, lanes: dict[str, Lane], connections: dict[str, tuple[Connection, ...]], successors: dict[str, tuple[str, ...]]
):
    """The road surface whose boundary stands for the kerb in the metrics' collision rule.

    SUMO's networks have no kerbs, and its drivers overrun the bare union of lanes and junction
    shapes (``area``) in tight turns: its vehicles pivot about the front bumper on the lane centre
    line, so the box cuts the inside of a curve (docs/sumo.md "Map geometry"). The surface is
    ``area`` plus, per junction connection, the path a car of the ego's size sweeps following it
    (:func:`turning_envelopes`) widened by ENVELOPE_MARGIN_M, so SUMO's reference driver keeps the
    paper's 5 cm there by construction; everywhere else the kerb is the lane edge or the junction
    outline as the network has it. Prepared for fast tests.
    """
    env = turning_envelopes(lanes, connections, successors, within=area, margin=ENVELOPE_MARGIN_M)
    surface = shapely.union_all([area, *env]) if env else area
    # adjacent lanes meet edge to edge; their union can keep zero-width slits along the shared
    # edge (seen on grid's left0A0: a car on the lane line read as touching the kerb). A closing
    # by CRACK_CLOSING_M seals slits narrower than twice that and keeps mitred corners.
    surface = shapely.buffer(shapely.buffer(surface, CRACK_CLOSING_M, join_style="mitre"), -CRACK_CLOSING_M,
                             join_style="mitre")
    shapely.prepare(surface)
    return surface


def stop_line(lane: Lane) -> np.ndarray:
    """(2, 2) end points (right, left) of the line across the end of ``lane``."""
    return _cap(lane.centerline[-1], lane.centerline[-1] - lane.centerline[-2], lane.width)


def _car_connections(roadmap: RoadMap, edge: str, next_edge: str) -> list[Connection]:
    out = []
    for lane_id in roadmap.edge_lanes.get(edge, ()):
        if not roadmap.lanes[lane_id].allows_car:
            continue
        for c in roadmap.connections.get(lane_id, ()):
            if roadmap.lanes[c.to_lane].edge_id == next_edge and roadmap.lanes[c.to_lane].allows_car:
                out.append(c)
    return out


def route_lane_sequence(roadmap: RoadMap, edges: tuple[str, ...]) -> list[str]:
    """Choose one car lane per route edge plus the internal lanes between them.

    Prefers keeping the lane index; changes lane only where the next connection demands it.
    """
    if not edges:
        raise RouteError("route is empty")
    for e in edges:
        if e not in roadmap.edge_lanes or roadmap.lanes[roadmap.edge_lanes[e][0]].is_internal:
            raise RouteError(f"route edge '{e}' is not in the network")
    # backward pass: lanes of each edge from which the rest of the route is drivable
    good: list[set[str]] = [set() for _ in edges]
    good[-1] = {lid for lid in roadmap.edge_lanes[edges[-1]] if roadmap.lanes[lid].allows_car}
    if not good[-1]:
        raise RouteError(f"route edge '{edges[-1]}' has no lane for cars")
    for i in range(len(edges) - 2, -1, -1):
        cs = [c for c in _car_connections(roadmap, edges[i], edges[i + 1]) if c.to_lane in good[i + 1]]
        if not cs:
            raise RouteError(f"route edges '{edges[i]}' -> '{edges[i + 1]}' are not connected for cars")
        good[i] = {lid for lid in roadmap.edge_lanes[edges[i]] if roadmap.lanes[lid].allows_car}
    seq: list[str] = []
    current = None
    for i, e in enumerate(edges):
        if i == len(edges) - 1:
            lane = current if current in good[i] else sorted(good[i])[0]
            seq.append(lane)
            break
        cs = [c for c in _car_connections(roadmap, e, edges[i + 1]) if c.to_lane in good[i + 1]]
        # prefer a connection from the lane we are on, then straight-through index keeping
        cs.sort(key=lambda c: (c.from_lane != current, roadmap.lanes[c.from_lane].index))
        c = cs[0]
        if current is not None and current != c.from_lane:
            seq.append(current)  # lane change on this edge: keep both, blended later
        seq.append(c.from_lane)
        if c.via:
            seq.append(c.via)
            # internal lanes may be split at junction-internal stops: follow the chain
            nxt = roadmap.successors.get(c.via, ())
            while nxt and roadmap.lanes[nxt[0]].is_internal:
                seq.append(nxt[0])
                nxt = roadmap.successors.get(nxt[0], ())
        current = c.to_lane
    return seq


def route_lane_lines(roadmap: RoadMap, route: Route) -> tuple[np.ndarray, ...]:
    """Centre lines (K, 2) of every car lane of the route's edges, plus the junction (internal)
    lanes of every car connection between consecutive route edges and those of ``route.lane_ids``:
    the lanes a driver following the route may use, lane changes included (off-route is measured
    from them)."""
    ids: list[str] = []
    for i, e in enumerate(route.edges):
        ids += [lid for lid in roadmap.edge_lanes.get(e, ()) if roadmap.lanes[lid].allows_car]
        if i + 1 < len(route.edges):
            for c in _car_connections(roadmap, e, route.edges[i + 1]):
                lane = c.via
                while lane and roadmap.lanes[lane].is_internal:
                    ids.append(lane)
                    nxt = roadmap.successors.get(lane, ())
                    lane = nxt[0] if nxt else ""
    ids += [lid for lid in route.lane_ids if lid in roadmap.lanes]
    return tuple(roadmap.lanes[lid].centerline for lid in dict.fromkeys(ids) if len(roadmap.lanes[lid].centerline) >= 2)


def build_route(roadmap: RoadMap, edges: tuple[str, ...]) -> Route:
    """Route centre line: lane centre lines joined; a lane change blends over LANE_CHANGE_LENGTH_M."""
    seq = route_lane_sequence(roadmap, edges)
    pts: list[np.ndarray] = []
    i = 0
    while i < len(seq):
        lane = roadmap.lanes[seq[i]]
        if i + 1 < len(seq) and roadmap.lanes[seq[i + 1]].edge_id == lane.edge_id:  # lane change
            target = roadmap.lanes[seq[i + 1]]
            pts.append(_blend(lane.centerline, target.centerline))
            i += 2
            continue
        pts.append(lane.centerline)
        i += 1
    line = np.concatenate(pts)
    keep = np.concatenate([[True], np.hypot(*np.diff(line, axis=0).T) > 1e-3])
    line = line[keep]
    return Route(edges=tuple(edges), centerline=line, arclength=polyline_arclength(line), lane_ids=tuple(seq))


def _blend(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A path that follows lane ``a`` then moves over to the parallel lane ``b`` near its end."""
    sa = polyline_arclength(a)
    length = sa[-1]
    n = max(int(length / 2.0), 4)
    s = np.linspace(0, length, n)
    pa = np.stack([np.interp(s, sa, a[:, 0]), np.interp(s, sa, a[:, 1])], -1)
    sb, _, _ = project_to_polyline(pa, b)
    sbl = polyline_arclength(b)
    pb = np.stack([np.interp(sb, sbl, b[:, 0]), np.interp(sb, sbl, b[:, 1])], -1)
    start = max(length - LANE_CHANGE_LENGTH_M - 5.0, length * 0.3)
    w = np.clip((s - start) / max(LANE_CHANGE_LENGTH_M, 1e-6), 0.0, 1.0)
    w = 3 * w**2 - 2 * w**3
    return pa * (1 - w[:, None]) + pb * w[:, None]
