"""SSM-style encounters, the collision split, nuPlan's at-fault rule and off-route over the route's
lanes, on hand-built episodes (no SUMO)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sncosim.metrics import events as ev
from sncosim.metrics import footprints as fp
from tests.episode_logs import AG_L, AG_W, VEH, agent, lead_x, make_log, straight


# ------------------------------------------------------------------------------------ following / oncoming
def test_oncoming_car_in_the_other_lane_is_no_encounter():
    # straight road, a car 30 m ahead in the opposite lane (3.2 m to the left) coming at 10 m/s
    onc = agent("onc", n=11, x0=lead_x(30.0), y0=3.2, theta=math.pi, v=10.0)
    onc["x"] = lead_x(30.0) - 10.0 * 0.1 * np.arange(11)  # westwards at 10 m/s
    log = make_log(straight(n=11), [onc])
    enc = fp.agent_encounters(log)
    assert (enc.kind == "").all() and np.isinf(enc.ttc).all()
    assert not ev.close_call(log).fired


def test_following_is_measured_along_a_curved_path():
    # route: a quarter circle of radius 30 m turning left; ego at its start, leader 20 m of arc on
    r = 30.0
    phi = np.linspace(0.0, math.pi / 2.0, 200)
    route = np.stack([r * np.sin(phi), r - r * np.cos(phi)], -1)
    ego = straight(n=1, v=10.0)  # at (0, 0) heading +x
    front = VEH.front_from_rear_axle
    s_lead = front + 20.0 + AG_L / 2.0  # arc length of the leader's centre
    a = s_lead / r
    lead = agent("lead", n=1, x0=r * math.sin(a), y0=r - r * math.cos(a), theta=a, v=5.0)
    log = make_log(ego, [lead], route=route)
    enc = fp.agent_encounters(log)
    assert enc.kind[0] == fp.FOLLOWING
    assert enc.gap[0] == pytest.approx(20.0, abs=0.1)  # along the arc, not the chord
    assert enc.ttc[0] == pytest.approx(enc.gap[0] / (10.0 - 5.0 * math.cos(0.0)), rel=0.02)
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert leader[0] == "lead" and hw[0] == pytest.approx(enc.gap[0] / 10.0)


# ------------------------------------------------------------------------------------ crossing
def _crossing_log(foe_front_to_conflict: float, foe_v: float = 10.0, ego_front_to_conflict: float = 20.0):
    """Ego east at 10 m/s, front bumper ``ego_front_to_conflict`` m before the crossing point of a
    foe driving north."""
    front = VEH.front_from_rear_axle
    ego = straight(n=1, v=10.0, x0=-ego_front_to_conflict - front)
    foe = agent("foe", n=1, x0=0.0, y0=-(foe_front_to_conflict + AG_L / 2.0), theta=math.pi / 2.0, v=foe_v)
    return make_log(ego, [foe])


def test_crossing_ttc_is_the_followers_time_to_the_conflict_area():
    # both arrive together: ego entry 20 - W_foe/2 = 19.1 m, foe entry 20 - W_ego/2 = 19.05 m
    enc = fp.agent_encounters(_crossing_log(20.0))
    assert enc.kind[0] == fp.CROSSING
    assert enc.gap[0] == pytest.approx(20.0 - AG_W / 2.0)
    assert enc.foe_entry[0] == pytest.approx(20.0 - VEH.width / 2.0)
    # the foe arrives first (1.905 s) and is still inside when the ego arrives (1.91 s): TTC = 1.91 s
    assert enc.ttc[0] == pytest.approx((20.0 - AG_W / 2.0) / 10.0)


def test_crossing_without_overlapping_occupancy_has_no_ttc():
    # foe 40 m out: it arrives at 3.9 s, after the ego has left the conflict area (2.57 s)
    enc = fp.agent_encounters(_crossing_log(40.0))
    assert enc.kind[0] == fp.CROSSING and np.isinf(enc.ttc[0])
    # a standing foe short of the conflict area never arrives: no TTC
    assert np.isinf(fp.agent_encounters(_crossing_log(5.0, foe_v=0.0)).ttc[0])


def test_crossing_leader_and_follower():
    # ego in at 1.91 s (entry 19.1 m), out at 2.57 s (+ W_foe + L_ego = 25.7 m)
    assert np.isinf(fp.agent_encounters(_crossing_log(12.0)).ttc[0])  # foe in 1.105 s, out 1.745 s: gone
    assert fp.agent_encounters(_crossing_log(15.0)).ttc[0] == pytest.approx(1.91)  # foe out at 2.045 s
    # the ego leads; the foe arrives at 2.305 s while the ego is still inside: TTC is the foe's
    assert fp.agent_encounters(_crossing_log(24.0)).ttc[0] == pytest.approx(2.305)


def test_crossing_close_call():
    log = _crossing_log(13.0, ego_front_to_conflict=12.0)  # ego in at 1.11 s, foe at 1.205 s
    assert fp.agent_encounters(log).ttc[0] == pytest.approx(1.205)
    r = ev.close_call(log)
    assert r.fired and r.other == "foe" and "ttc (crossing)" in r.detail


def test_pedestrians_are_not_ssm_encounters():
    ped = agent("ped", n=1, x0=lead_x(10.0), v=0.0, length=0.5, width=0.5, kind="pedestrian")
    assert fp.agent_encounters(make_log(straight(n=1), [ped])).kind[0] == ""


# ------------------------------------------------------------------------------------ collision split
def test_parked_car_is_a_static_collision():
    log = make_log(straight(), [agent("parked", x0=lead_x(20.0), v=0.0)])
    assert ev.collision_static(log).fired and ev.collision_static(log).other == "parked"
    assert not ev.collision_agent(log).fired and not ev.collision_kerb(log).fired
    assert ev.collision(log).fired and ev.collision(log).first_time == ev.collision_static(log).first_time
    assert ev.collision_at_fault(log).fired  # stopped track: the ego's fault


def test_rear_ending_a_slower_car_is_at_fault():
    log = make_log(straight(v=10.0), [agent("slow", x0=lead_x(5.0), v=5.0)])
    assert ev.collision_agent(log).fired and not ev.collision_static(log).fired
    r = ev.collision_at_fault(log)
    assert r.fired and "active_front" in r.detail


def test_being_rear_ended_is_not_at_fault():
    # a faster car from behind drives into the ego
    behind = agent("fast", x0=-VEH.rear_overhang - AG_L / 2.0 - 3.0, v=15.0)
    log = make_log(straight(v=10.0), [behind])
    assert ev.collision_agent(log).fired
    r = ev.collision_at_fault(log)
    assert not r.fired and "active_rear" in r.detail


def test_a_stopped_ego_that_is_struck_is_not_at_fault():
    # the ego stands; a car passes through its side
    side = agent("side", x0=VEH.center_from_rear_axle - 15.0, y0=1.5, v=10.0)
    log = make_log(straight(v=0.0), [side])
    assert ev.collision_agent(log).fired
    r = ev.collision_at_fault(log)
    assert not r.fired and "stopped_ego" in r.detail


# ------------------------------------------------------------------------------------ off-route
def test_off_route_counts_every_lane_of_the_route():
    # the route's centre line is lane 0 (y = 0); the route's edge also has a lane at y = 12 m
    ego = straight(y0=11.0)
    log = make_log(ego)
    assert ev.off_route(log).fired  # 11 m from the single centre line
    lanes = (np.array([[-100.0, 0.0], [500.0, 0.0]]), np.array([[-100.0, 12.0], [500.0, 12.0]]))
    log = replace(log, route_lanes=lanes)
    r = ev.off_route(log)
    assert not r.fired and r.value == pytest.approx(1.0)
    assert ev.off_route(replace(make_log(straight(y0=23.0)), route_lanes=lanes)).fired
