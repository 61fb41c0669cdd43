"""Inserting the ego into SUMO and moving it with moveToXY (recipe and traps: docs/sumo.md)."""

from __future__ import annotations

import math

from sncosim.types import VehicleParams

EGO_ID = "ego"
EGO_TYPE = "sncosim_ego"  # defined in sncosim/data/ego_vtype.add.xml
EGO_ROUTE = "sncosim_ego_route"
# SUMO clamps the speed it infers for a moved vehicle to lane limit x speedFactor: give the moved
# ego a large factor so a commanded 20 m/s is read back as 20 m/s (docs/sumo.md).
MOVED_SPEED_FACTOR = 2.0
# moveToXY keepRoute bits: 1 = map onto the ego's route. Under the sublane model
# (session.LATERAL_RESOLUTION_M) SUMO then keeps the ego's exact lane position and lateral offset,
# registers it on every lane its box covers, and its neighbours brake for or steer around it.
# keepRoute=2 (exact x, y on any edge) also kept the offset, but a car in the neighbour lane did
# not perceive the part of the ego over its lane and drove through it (docs/sumo.md). Limit of 1:
# past the outer lane of a route edge SUMO clamps the offset (the ego 0.9 m beyond the kerb is
# 0.35 m nearer the road in SUMO; bench/realism.py reports that distance for every run).
MOVE_KEEP_ROUTE = 1


class EgoInsertionError(RuntimeError):
    """The ego could not be put on the road (blocked insertion, impossible route)."""


def add_ego(route_edges: tuple[str, ...], depart_lane: int) -> None:
    """Add the ego with its full route, departing now on lane index ``depart_lane`` of the first
    edge (the lane the route's centre line starts on); SUMO drives it until the handover."""
    import libsumo as ls

    try:
        ls.route.add(EGO_ROUTE, list(route_edges))
        ls.vehicle.add(EGO_ID, EGO_ROUTE, typeID=EGO_TYPE, depart="now", departLane=str(depart_lane), departSpeed="max")
    except Exception as e:
        raise EgoInsertionError(f"ego route rejected by SUMO: {e}") from None


# While SUMO drives the ego (lead-in, expert) it changes lanes only where its route demands it
# (strategic changes, safely): no overtaking for speed or keep-right moves away from the lane
# sequence of the route's centre line.
REFERENCE_LANE_CHANGE_MODE = 0b1000000001


def on_inserted() -> None:
    """Once the ego is on the road: SUMO drives it as the reference driver until the handover."""
    import libsumo as ls

    ls.vehicle.setLaneChangeMode(EGO_ID, REFERENCE_LANE_CHANGE_MODE)


def ego_present() -> bool:
    import libsumo as ls

    return EGO_ID in ls.vehicle.getIDList()


def hand_over() -> None:
    """From now on the harness moves the ego: SUMO must not override speed or lane changes."""
    import libsumo as ls

    ls.vehicle.setSpeedMode(EGO_ID, 0)
    ls.vehicle.setLaneChangeMode(EGO_ID, 0)
    ls.vehicle.setSpeedFactor(EGO_ID, MOVED_SPEED_FACTOR)


def move_ego(x: float, y: float, theta: float, vehicle: VehicleParams, lane_hint: str = "") -> None:
    """Place the ego's rear axle at (x, y) with heading theta (rad); SUMO takes the front bumper.
    Takes effect in the next simulation step."""
    import libsumo as ls

    fx = x + vehicle.front_from_rear_axle * math.cos(theta)
    fy = y + vehicle.front_from_rear_axle * math.sin(theta)
    edge, lane = "", -1
    if lane_hint and not lane_hint.startswith(":"):
        edge, _, idx = lane_hint.rpartition("_")
        lane = int(idx) if idx.isdigit() else -1
    ls.vehicle.moveToXY(EGO_ID, edge, lane, fx, fy, (90.0 - math.degrees(theta)) % 360.0, MOVE_KEEP_ROUTE)


def report_ego_speed(speed: float, accel: float) -> None:
    """After a step: make SUMO report the ego's true speed and acceleration (m/s, m/s^2)
    instead of the mean speed it inferred from the last displacement; traffic reacts to these."""
    import libsumo as ls

    ls.vehicle.setPreviousSpeed(EGO_ID, speed, accel)


def ego_collisions() -> list[tuple[str, str]]:
    """(collider, victim) pairs SUMO reported in the last step that involve the ego."""
    import libsumo as ls

    return [(c.collider, c.victim) for c in ls.simulation.getCollisions() if EGO_ID in (c.collider, c.victim)]
