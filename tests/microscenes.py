"""Hand-built Observations on a straight road along +x (no SUMO): the planners' micro-scenes."""

from __future__ import annotations

import numpy as np

from sncosim.geometry import polyline_arclength
from sncosim.types import AgentKind, AgentTrack, EgoState, Lane, LinkAhead, Observation, Route, VehicleParams

ROAD_LENGTH_M = 400.0


def straight_route(length: float = ROAD_LENGTH_M) -> Route:
    line = np.stack([np.linspace(0.0, length, 81), np.zeros(81)], axis=-1)
    return Route(edges=("e0",), centerline=line, arclength=polyline_arclength(line), lane_ids=("e0_0",))


def car(aid: str, x: float, y: float = 0.0, v: float = 0.0, theta: float = 0.0, kind=AgentKind.CAR,
        length: float = 4.5, width: float = 1.8, stopped_for_s: float = 0.0) -> AgentTrack:
    return AgentTrack(aid, kind, x, y, theta, v, 0.0, length, width, "e0_0", np.array([[x, y, theta, v]]),
                      stopped_for_s)


def red_light(distance: float, state: str = "r", foes: tuple[str, ...] = ()) -> LinkAhead:
    x = 10.0 + VehicleParams().front_from_rear_axle + distance  # ego rear axle at x = 10
    return LinkAhead("e0_0", "e1_0", ":j_0_0", state, distance, state in "GMO", "j", np.array([[x, -1.6], [x, 1.6]]),
                     "j", foes)


def observation(v: float = 10.0, a: float = 0.0, agents=(), links=(), x: float = 10.0, y: float = 0.0,
                theta: float = 0.0, time: float = 0.0, speed_limit: float = 13.89) -> Observation:
    route = straight_route()
    ego = EgoState(time, x, y, theta, v, a)
    hist = np.array([[time - 0.1 * k, x - v * 0.1 * k, y, theta, v] for k in range(10, -1, -1)])
    lane = Lane(id="e0_0", edge_id="e0", index=0, centerline=route.centerline, width=3.2, speed_limit=speed_limit,
                allows_car=True, is_internal=False, length=float(route.arclength[-1]))
    return Observation(time=time, ego=ego, ego_history=hist, agents=tuple(agents), lanes=(lane,), crosswalks=(),
                       links_ahead=tuple(links), junction_foes=(), route=route, route_progress=x, ego_lane_id="e0_0",
                       speed_limit=speed_limit)
