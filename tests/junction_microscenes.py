"""Hand-built micro-scenes (no SUMO) for the fallback tests and bench: a two-way road and a crossing road.

A straight two-way road along +x: the ego's lane 'e_0' (centre y = 0, 3.2 m wide) from x = -100
to x = 400, the oncoming lane 'w_0' (centre y = 3.2) and, optionally, a crossing road along +y
at x = ``junction_x`` with internal lanes. Everything the checks need, built from types.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely.geometry import LineString, box

from sncosim.geometry import polyline_arclength, project_to_polyline
from sncosim.kinematics import KinematicLimits, rollout
from sncosim.roadmap import Connection, RoadMap, stop_line
from sncosim.types import (
    AgentKind,
    AgentTrack,
    Crosswalk,
    EgoState,
    JunctionFoe,
    Lane,
    LinkAhead,
    Observation,
    Route,
    Trajectory,
    VehicleParams,
)

LANE_W = 3.2
JUNCTION_X = 60.0


def _lane(lid, edge, pts, internal=False, speed=13.89):
    pts = np.asarray(pts, float)
    return Lane(id=lid, edge_id=edge, index=0, centerline=pts, width=LANE_W, speed_limit=speed, allows_car=True,
                    is_internal=internal, length=float(polyline_arclength(pts)[-1]))


def roadmap(junction_x: float = JUNCTION_X) -> RoadMap:
    """East-west road crossed by a north-south road at ``junction_x``; internal lanes ':j_*'."""
    jx, h = junction_x, 2 * LANE_W
    lanes = {
        "e_0": _lane("e_0", "e", [(-100, 0), (jx - h, 0)]),
        ":j_0_0": _lane(":j_0_0", ":j_0", [(jx - h, 0), (jx + h, 0)], internal=True),
        "e2_0": _lane("e2_0", "e2", [(jx + h, 0), (400, 0)]),
        "w_0": _lane("w_0", "w", [(400, LANE_W), (-100, LANE_W)]),
        "n_0": _lane("n_0", "n", [(jx + LANE_W / 2, -100), (jx + LANE_W / 2, -h)]),
        ":j_1_0": _lane(":j_1_0", ":j_1", [(jx + LANE_W / 2, -h), (jx + LANE_W / 2, h + LANE_W)], internal=True),
        "n2_0": _lane("n2_0", "n2", [(jx + LANE_W / 2, h + LANE_W), (jx + LANE_W / 2, 100)]),
    }
    # a signalised left turn e_0 -> n2_0, split like SUMO's at an internal junction (':j_3_0' crosses
    # the oncoming lane), and the oncoming approach wa_0 (westbound, tls 'tl' link 1) through ':j_4_0'
    lanes[":j_2_0"] = _lane(":j_2_0", ":j_2", [(jx - h, 0), (jx - 3.0, 0.4), (jx - 0.5, 1.6)], internal=True)
    lanes[":j_3_0"] = _lane(":j_3_0", ":j_3", [(jx - 0.5, 1.6), (jx + 1.0, 3.4), (jx + LANE_W / 2, 5.5),
                                               (jx + LANE_W / 2, h + LANE_W)], internal=True)
    lanes["wa_0"] = _lane("wa_0", "wa", [(300, LANE_W), (jx + h, LANE_W)])
    lanes[":j_4_0"] = _lane(":j_4_0", ":j_4", [(jx + h, LANE_W), (jx - h, LANE_W)], internal=True)
    conns = {
        "e_0": (Connection("e_0", "e2_0", ":j_0_0", "", -1, "s", "m"),
                Connection("e_0", "n2_0", ":j_2_0", "tl", 0, "l", "o")),
        "n_0": (Connection("n_0", "n2_0", ":j_1_0", "", -1, "s", "M"),),
        "wa_0": (Connection("wa_0", "w_0", ":j_4_0", "tl", 1, "s", "o"),),
    }
    successors = {"e_0": (":j_0_0", ":j_2_0"), ":j_0_0": ("e2_0",), "n_0": (":j_1_0",), ":j_1_0": ("n2_0",),
                  ":j_2_0": (":j_3_0",), ":j_3_0": ("n2_0",), "wa_0": (":j_4_0",), ":j_4_0": ("w_0",)}
    polys = [LineString(lg.centerline).buffer(LANE_W / 2, cap_style="flat") for lg in lanes.values()]
    polys.append(box(jx - h, -h, jx + h, h + LANE_W))
    area = shapely.unary_union(polys)
    shapely.prepare(area)
    ids = tuple(lanes)
    fields = dict(
        path="<microscene>", lanes=lanes, connections=conns, successors=successors, drivable_area=area,
        crosswalks={}, junction_shapes={}, edge_lanes={lg.edge_id: (lid,) for lid, lg in lanes.items()},
        edge_to_node={"e": "j", "n": "j", "w": "j0", "wa": "j"}, edge_from_node={"e2": "j", "n2": "j"},
        lane_tree=shapely.STRtree([LineString(lanes[i].centerline) for i in ids]), lane_tree_ids=ids,
        stop_lines={lid: stop_line(lg) for lid, lg in lanes.items()},
    )
    known = {f.name for f in dataclasses.fields(RoadMap)}
    return RoadMap(**{k: v for k, v in fields.items() if k in known})


def route(junction_x: float = JUNCTION_X) -> Route:
    line = np.array([[-100.0, 0.0], [junction_x, 0.0], [400.0, 0.0]])
    return Route(edges=("e", "e2"), centerline=line, arclength=polyline_arclength(line),
                 lane_ids=("e_0", ":j_0_0", "e2_0"))


def left_turn_route(junction_x: float = JUNCTION_X) -> Route:
    """e_0, the two parts of the left turn, n2_0 (centre line through the internal lanes)."""
    lanes = roadmap(junction_x).lanes
    ids = ("e_0", ":j_2_0", ":j_3_0", "n2_0")
    pts = [lanes[ids[0]].centerline[:-1]] + [lanes[i].centerline[:-1] for i in ids[1:-1]] + [lanes[ids[-1]].centerline]
    line = np.concatenate(pts)
    return Route(edges=("e", "n2"), centerline=line, arclength=polyline_arclength(line), lane_ids=ids)


def turn_route(radius: float = 12.0, x_turn: float = 40.0) -> Route:
    """A straight lane along +x that turns right (90 deg, ``radius`` m) at ``x_turn`` and goes to -y."""
    a = np.linspace(0.0, np.pi / 2, 40)
    arc = np.stack([x_turn + radius * np.sin(a), -radius + radius * np.cos(a)], 1)
    line = np.concatenate([[[-100.0, 0.0]], arc, [[x_turn + radius, -radius - 200.0]]])
    return Route(edges=("e",), centerline=line, arclength=polyline_arclength(line), lane_ids=("e_0",))


def agent(aid, x, y, theta=0.0, v=0.0, kind=AgentKind.CAR, length=4.5, width=1.8, lane_id="e_0",
          stopped_for_s=0.0, a=0.0) -> AgentTrack:
    hist = np.array([[x - v * np.cos(theta) * 0.1 * k, y - v * np.sin(theta) * 0.1 * k, theta, v]
                     for k in range(5, -1, -1)])
    return AgentTrack(id=aid, kind=kind, x=x, y=y, theta=theta, v=v, a=a, length=length, width=width,
                      lane_id=lane_id, history=hist, stopped_for_s=stopped_for_s)


def link(state: str, distance: float, from_lane="e_0", via=":j_0_0", foes=(), to_lane="e2_0") -> LinkAhead:
    x = -100 + 0 * distance
    return LinkAhead(from_lane=from_lane, to_lane=to_lane, via_lane=via, state=state, distance=distance,
                     has_priority=state in "GMO", tls_id="tl" if state in "GgyYru" else "",
                     stop_line=np.array([[x, -LANE_W / 2], [x, LANE_W / 2]]), junction_id="j", foes=tuple(foes))


def observation(v: float = 10.0, x: float = 0.0, y: float = 0.0, theta: float = 0.0, a: float = 0.0,
                agents=(), links=(), junction_foes=(), crosswalks=(), speed_limit: float = 13.89,
                vehicle: VehicleParams | None = None, history_v=None, route_: Route | None = None,
                ego_lane_id: str = "e_0", kappa: float = 0.0, tls_states=None) -> Observation:
    """The ego on ``ego_lane_id`` at (x, y) heading ``theta`` at speed ``v`` (route ``route_``, default
    the straight one); links default to none."""
    vehicle = vehicle or VehicleParams()
    ego = EgoState(time=0.0, x=x, y=y, theta=theta, v=v, a=a, kappa=kappa)
    hv = v if history_v is None else history_v
    hist = np.array([[-0.1 * k, x - hv * 0.1 * k * np.cos(theta), y - hv * 0.1 * k * np.sin(theta), theta, hv]
                     for k in range(10, -1, -1)])
    r = route() if route_ is None else route_
    progress = float(project_to_polyline(np.array([[x, y]]), r.centerline, r.arclength)[0][0])
    return Observation(
        time=0.0, ego=ego, ego_history=hist, agents=tuple(agents), lanes=(), crosswalks=tuple(crosswalks),
        links_ahead=tuple(links), junction_foes=tuple(junction_foes), route=r, route_progress=progress,
        ego_lane_id=ego_lane_id, speed_limit=speed_limit, vehicle=vehicle, tls_states=dict(tls_states or {}),
    )


def with_stop_line(obs: Observation, state: str, x_line: float) -> Observation:
    """``obs`` with one link ahead whose stop line is at x = ``x_line``."""
    dist = x_line - (obs.ego.x + obs.vehicle.front_from_rear_axle)
    lk = link(state, dist)
    lk = LinkAhead(**{**lk.__dict__, "stop_line": np.array([[x_line, -LANE_W / 2], [x_line, LANE_W / 2]])})
    return Observation(**{**obs.__dict__, "links_ahead": (lk,)})


def constant(obs: Observation, steps: int = 40, dt: float = 0.1, jerk: float = 0.0, kappa: float = 0.0,
             a0: float | None = None) -> Trajectory:
    """Rollout from the ego state with constant jerk and curvature (generous clip limits)."""
    e = obs.ego if a0 is None else EgoState(**{**obs.ego.__dict__, "a": a0})
    lim = KinematicLimits(max_jerk=100, max_accel=20, max_decel=20, max_curvature=5, max_speed=60)
    return rollout(e, np.full(steps, jerk), np.full(steps, kappa), dt, lim)


def junction_foe(foe_id, ego_distance, foe_distance, must_yield=True, size=4.0) -> JunctionFoe:
    return JunctionFoe(foe_id=foe_id, ego_distance=ego_distance, foe_distance=foe_distance,
                       ego_exit_distance=ego_distance + size, foe_exit_distance=foe_distance + size,
                       ego_must_yield=must_yield)


def crosswalk(x0: float, width: float = 4.0, peds=()) -> Crosswalk:
    poly = np.array([[x0, -LANE_W / 2 - 2], [x0 + width, -LANE_W / 2 - 2], [x0 + width, LANE_W * 1.5 + 2],
                     [x0, LANE_W * 1.5 + 2]])
    return Crosswalk(id=f"cw{x0:g}", polygon=poly, pedestrians=tuple(peds))
