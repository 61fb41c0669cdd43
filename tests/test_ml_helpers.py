"""Hand-built observations and tiny models for the ML tests (no SUMO)."""

from __future__ import annotations

import numpy as np

from sncosim.geometry import polyline_arclength
from sncosim.ml.features import FeatureConfig
from sncosim.ml.model import ModelConfig
from sncosim.types import (
    AgentKind,
    AgentTrack,
    Crosswalk,
    EgoState,
    Lane,
    LinkAhead,
    Observation,
    Route,
)

TINY_FEATURES = FeatureConfig(max_agents=3, max_lanes=4, max_crosswalks=1, max_stop_lines=1)
TINY_MODEL = ModelConfig(subgraph_width=16, subgraph_layers=2, d_model=32, num_heads=2, global_layers=1,
                         ff_width=32, mlp_width=64)


def make_obs(x=100.0, y=50.0, theta=0.3, v=8.0, agent_ahead=12.0, signal="r", n_agents=2) -> Observation:
    """Ego on a straight road along ``theta``; agents ahead; one lane with a link (signal) ahead."""
    c, s = np.cos(theta), np.sin(theta)
    fwd = np.array([c, s])
    left = np.array([-s, c])
    p0 = np.array([x, y])
    hist = np.array([[-(9 - i) * 0.1, *(p0 - fwd * v * 0.1 * (9 - i)), theta, v] for i in range(10)])
    hist[:, 0] += 10.0
    agents = []
    for k in range(n_agents):
        ap = p0 + fwd * (agent_ahead + 10 * k)
        ah = np.array([[*(ap - fwd * 5.0 * 0.1 * (9 - i)), theta, 5.0] for i in range(10)])
        agents.append(AgentTrack(id=f"a{k}", kind=AgentKind.CAR if k == 0 else AgentKind.PEDESTRIAN, x=ap[0], y=ap[1],
                                 theta=theta, v=5.0, a=0.0, length=4.5, width=1.8, lane_id="L0", history=ah))
    line = np.stack([p0 - fwd * 100, p0 + fwd * 100])
    side = np.stack([p0 - fwd * 100 + left * 3.2, p0 + fwd * 100 + left * 3.2])
    far = np.stack([p0 + left * 500, p0 + left * 500 + fwd * 10])
    def lane(lid, edge, centerline):
        return Lane(id=lid, edge_id=edge, index=0, centerline=centerline, width=3.2, speed_limit=13.9, allows_car=True,
                    is_internal=False, length=float(polyline_arclength(centerline)[-1]))

    lanes = (lane("L0", "E0", line), lane("L1", "E1", side), lane("Lfar", "E9", far))  # only L0 is on the route
    cw_c = p0 + fwd * 60
    cw = Crosswalk("c0", np.stack([cw_c - left * 5 - fwd, cw_c + left * 5 - fwd, cw_c + left * 5 + fwd,
                                   cw_c - left * 5 + fwd, cw_c - left * 5 - fwd]))
    stop = np.stack([p0 + fwd * 50 - left * 1.6, p0 + fwd * 50 + left * 1.6])
    link = LinkAhead("L0", "L2", ":J_0", signal, 47.0, signal in "GMO", "J", stop)
    route = Route(("E0",), line, polyline_arclength(line), ("L0",))
    return Observation(
        time=10.0, ego=EgoState(10.0, x, y, theta, v), ego_history=hist, agents=tuple(agents), lanes=lanes,
        crosswalks=(cw,), links_ahead=(link,), junction_foes=(), route=route, route_progress=100.0,
        ego_lane_id="L0", speed_limit=13.9,
    )
