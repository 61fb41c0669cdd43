"""Hand-built EpisodeLogs for the metrics tests: straight-line ego and agents, no SUMO."""

from __future__ import annotations

import math

import numpy as np
import shapely

from sncosim.types import AgentTable, EpisodeLog, VehicleParams

VEH = VehicleParams()  # length 4.8, width 1.9, rear overhang 1.0 -> front bumper 3.8 m ahead of the axle
DT = 0.1
HALF_W = VEH.width / 2.0  # 0.95
AG_L, AG_W = 4.5, 1.8


# ------------------------------------------------------------------------------------ helpers
def straight(n: int = 51, v: float = 10.0, x0: float = 0.0, y0: float = 0.0, theta: float = 0.0) -> np.ndarray:
    """(n, 7) rear-axle states moving at constant speed v along heading theta."""
    t = DT * np.arange(n)
    s = np.zeros((n, 7))
    s[:, 0] = x0 + v * t * math.cos(theta)
    s[:, 1] = y0 + v * t * math.sin(theta)
    s[:, 2] = theta
    s[:, 3] = v
    return s


def agent(aid, n=51, x0=0.0, y0=0.0, theta=0.0, v=0.0, length=AG_L, width=AG_W, kind="car") -> dict:
    """One agent (box centre) moving straight at constant speed, one row per step."""
    st = straight(n, v, x0, y0, theta)
    return dict(
        step=np.arange(n),
        id=np.full(n, aid, dtype=object),
        kind=np.full(n, kind, dtype=object),
        x=st[:, 0],
        y=st[:, 1],
        theta=st[:, 2],
        length=np.full(n, length),
        width=np.full(n, width),
        v=st[:, 3],
    )


def table(*agents: dict) -> AgentTable:
    if not agents:
        return AgentTable.empty()
    cols = {k: np.concatenate([a[k] for a in agents]) for k in agents[0]}
    return AgentTable(**cols)


ROUTE = np.array([[-100.0, 0.0], [500.0, 0.0]])


def lane_area(y_lo: float = -1.6, y_hi: float = 1.6):
    """A straight 3.2 m lane (x from -100 to 500) as the drivable area."""
    return shapely.box(-100.0, y_lo, 500.0, y_hi)


def make_log(ego, agents=(), reference="same", drivable=None, route=ROUTE) -> EpisodeLog:
    ego = np.asarray(ego, dtype=float)
    n = len(ego)
    ref = ego.copy() if isinstance(reference, str) and reference == "same" else reference
    return EpisodeLog(
        scene_id="test",
        planner="unit",
        seed=0,
        dt=DT,
        times=DT * np.arange(n),
        ego=ego,
        vehicle=VEH,
        agents=table(*agents),
        route_centerline=route,
        reference_ego=ref,
        drivable_area=drivable,
    )


def lead_x(gap: float, ego_x: float = 0.0) -> float:
    """Box-centre x of an aligned agent whose rear edge is ``gap`` ahead of the ego's front bumper."""
    return ego_x + VEH.front_from_rear_axle + gap + AG_L / 2.0


def one_step(gap: float, ego_v: float = 10.0, lead_v: float = 0.0, lead_theta: float = 0.0, lead_y: float = 0.0):
    lead = agent("lead", n=1, x0=lead_x(gap), y0=lead_y, theta=lead_theta, v=lead_v)
    return make_log(straight(n=1, v=ego_v), [lead])
