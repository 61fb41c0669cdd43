"""The paper's five closed-loop events on hand-built straight-line episodes (no SUMO)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from sncosim.metrics import events as ev
from sncosim.metrics import footprints as fp
from sncosim.metrics.registry import BUILTIN_NAMES, score_events
from sncosim.types import JERK
from tests.episode_logs import AG_W, DT, HALF_W, VEH, agent, lane_area, lead_x, make_log, one_step, straight


# ------------------------------------------------------------------------------------ clean
def test_clean_episode_fires_nothing():
    ego = straight()
    log = make_log(ego, [agent("lead", x0=lead_x(25.0), v=10.0)], drivable=lane_area())
    res = score_events(log)
    assert tuple(res) == BUILTIN_NAMES
    assert not any(r.fired for r in res.values()), {k: r.detail for k, r in res.items()}
    assert all(r.first_time is None for r in res.values())


def test_event_result_is_frozen():
    r = ev.EventResult(False, None, 1.0, "x")
    with pytest.raises(AttributeError):
        r.fired = True  # type: ignore[misc]


# ------------------------------------------------------------------------------------ collision
def test_collision_rear_end_with_static_obstacle():
    # parked car 20 m ahead; ego drives at 10 m/s for 5 s and hits it after ~2 s
    log = make_log(straight(), [agent("parked", x0=lead_x(20.0), v=0.0)])
    r = ev.collision(log)
    assert r.fired and r.other == "parked"
    assert r.value == 0.0
    assert r.first_time == pytest.approx(2.0)  # gap 20 - 10 t < 0.05 m first at the t = 2.0 s step


def test_collision_lane_straddling_overlaps_neighbour_lane():
    # ego straddles the lane line at y = 1.6; a car drives alongside in the lane centred at y = 3.2
    ego = straight(y0=1.6)
    nb = agent("nb", x0=VEH.center_from_rear_axle, y0=3.2, v=10.0)
    r = ev.collision(make_log(ego, [nb]))
    assert r.fired and r.other == "nb" and r.first_time == 0.0
    assert not ev.close_call(make_log(ego, [nb])).fired  # suppressed: the episode has a collision


@pytest.mark.parametrize(
    "lateral_gap, collides, close", [(0.02, True, False), (0.20, False, True), (0.30, False, False)]
)
def test_side_by_side_lateral_gaps(lateral_gap, collides, close):
    y = HALF_W + AG_W / 2.0 + lateral_gap
    log = make_log(straight(), [agent("side", x0=VEH.center_from_rear_axle, y0=y, v=10.0)])
    c, cc = ev.collision(log), ev.close_call(log)
    assert c.fired is collides
    assert cc.fired is close
    assert c.value == pytest.approx(lateral_gap, abs=1e-9)
    if close:
        assert cc.other == "side" and "distance" in cc.detail
    # a side-by-side car is not ahead: no leader, no TTC / headway
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert np.isinf(ttc).all() and np.isinf(hw).all() and (leader == "").all()


def test_collision_includes_pedestrians():
    ped = agent("ped", x0=10.0, y0=0.0, v=0.0, length=0.5, width=0.5, kind="pedestrian")
    assert ev.collision(make_log(straight(), [ped])).other == "ped"


def test_road_boundary_inside_lane_is_clean():
    r = ev.collision(make_log(straight(), drivable=lane_area()))
    assert not r.fired
    # no tolerance: the kerb is the drivable area's edge at 1.6 m, the footprint edge at 0.95 m
    assert r.value == pytest.approx(1.6 - HALF_W, abs=1e-6)
    assert not ev.collision_kerb(make_log(straight(), drivable=lane_area())).fired


def test_road_boundary_within_5cm_fires_as_kerb_collision():
    # footprint edge 3 cm inside the boundary: "< 5 cm from the road boundary"
    log = make_log(straight(y0=1.6 - 0.03 - HALF_W), drivable=lane_area())
    r = ev.collision(log)
    assert r.fired and r.other == "road_boundary"
    assert r.value == pytest.approx(0.03, abs=1e-6)
    k = ev.collision_kerb(log)
    assert k.fired and k.first_time == 0.0
    assert not ev.collision_agent(log).fired and not ev.collision_static(log).fired
    assert ev.collision_at_fault(log).fired  # a kerb strike is always the ego's doing
    # 6 cm inside: clean
    assert not ev.collision(make_log(straight(y0=1.6 - 0.06 - HALF_W), drivable=lane_area())).fired


def test_road_boundary_one_metre_outside_reports_the_penetration_depth():
    log = make_log(straight(y0=1.6 + 1.0 + HALF_W), drivable=lane_area())
    r = ev.collision(log)
    assert r.fired and r.other == "road_boundary" and r.first_time == 0.0
    assert r.value == pytest.approx(-(1.0 + VEH.width), abs=1e-6)  # farthest point beyond the kerb


def test_penetration_depth_is_not_corner_overhang():
    # a rounded sidewalk corner (disc of radius 3 m at the origin) that the box's long edge cuts
    # across: all four corners are on the road, the edge's middle is 0.67 m into the kerb
    depth = 0.67
    road = shapely.box(-50, -50, 50, 50).difference(shapely.Point(0, depth - 3.0).buffer(3.0, quad_segs=64))
    box = shapely.box(-2.0, 0.0, 2.0, 1.9)
    assert all(road.contains(shapely.Point(c)) or road.touches(shapely.Point(c)) for c in box.exterior.coords[:4])
    d = fp.penetration_depth(np.array([box]), road)[0]
    assert d == pytest.approx(depth, abs=fp.PENETRATION_GRID_M)
    assert fp.penetration_depth(np.array([shapely.box(10, 10, 12, 11)]), road)[0] == 0.0


def test_road_boundary_cutting_a_corner_fires():
    # an L-shaped road: east along y in [-1.6, 1.6] to x = 50, then north along x in [46.8, 50]
    area = shapely.union(shapely.box(-100, -1.6, 50, 1.6), shapely.box(46.8, -1.6, 50, 200))
    diag = np.arctan2(30.0, 30.0)
    ego = straight(n=41, v=10.0, x0=20.0, y0=0.0, theta=diag)  # cuts across the inside corner
    r = ev.collision(make_log(ego, drivable=area))
    assert r.fired and r.other == "road_boundary"


def test_road_boundary_skipped_without_drivable_area():
    log = make_log(straight(y0=30.0), drivable=None, route=np.array([[-100.0, 30.0], [500.0, 30.0]]))
    assert fp.road_boundary_clearance(log) is None
    assert not ev.collision(log).fired


def test_road_boundary_with_a_median_hole():
    # the road surface has a hole (median island) the ego drives into
    area = shapely.Polygon(
        [(-100, -10), (500, -10), (500, 10), (-100, 10)], holes=[[(20, -3), (60, -3), (60, 3), (20, 3)]]
    )
    r = ev.collision(make_log(straight(), drivable=area))
    assert r.fired and r.other == "road_boundary"
    assert 0.0 < r.first_time < 2.0


# ------------------------------------------------------------------------------------ close call
def test_ttc_just_under_and_over_threshold():
    # stopped car ahead, ego at 10 m/s: TTC = gap / 10; headway = gap / 10 as well (> 1 s here)
    under, over = one_step(14.8), one_step(15.2)
    ttc, hw, leader = fp.ttc_and_headway(under)
    assert ttc[0] == pytest.approx(1.48) and hw[0] == pytest.approx(1.48) and leader[0] == "lead"
    r = ev.close_call(under)
    assert r.fired and r.detail.startswith("ttc") and r.other == "lead" and r.value == pytest.approx(1.48)
    assert not ev.close_call(over).fired
    assert fp.ttc_and_headway(over)[0][0] == pytest.approx(1.52)


@pytest.mark.parametrize("gap, fires", [(9.5, True), (10.5, False)])
def test_headway_under_and_over_one_second(gap, fires):
    # leader at the ego's speed: gap constant, TTC undefined, headway = gap / v
    log = make_log(straight(), [agent("lead", x0=lead_x(gap), v=10.0)])
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert np.isinf(ttc).all()
    np.testing.assert_allclose(hw, gap / 10.0)
    assert (leader == "lead").all()
    r = ev.close_call(log)
    assert r.fired is fires
    if fires:
        assert r.detail.startswith("headway") and r.other == "lead" and r.first_time == 0.0


def test_closing_on_slower_leader_first_time():
    # ego 15 m/s, leader 5 m/s, gap 30.5 m: TTC = 3.05 - t, headway = (30.5 - 10 t) / 15 (2 s, no contact)
    log = make_log(straight(n=21, v=15.0), [agent("slow", n=21, x0=lead_x(30.5), v=5.0)])
    ttc, hw, _ = fp.ttc_and_headway(log)
    np.testing.assert_allclose(ttc, 3.05 - log.times, atol=1e-9)
    np.testing.assert_allclose(hw, (30.5 - 10.0 * log.times) / 15.0, atol=1e-9)
    r = ev.close_call(log)
    assert r.fired and r.first_time == pytest.approx(1.6, abs=1e-9)  # first step with TTC < 1.5 (and hw < 1)


def test_oncoming_in_other_lane_is_not_a_leader():
    ego = straight(n=51, v=10.0)
    onc = agent("onc", n=51, x0=60.0, y0=3.2, theta=math.pi, v=10.0)  # passes the ego at t ~ 3 s
    log = make_log(ego, [onc])
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert np.isinf(ttc).all() and np.isinf(hw).all() and (leader == "").all()
    assert not ev.close_call(log).fired
    assert not ev.collision(log).fired


def test_head_on_in_the_ego_lane_has_no_ssm_ttc_and_is_no_leader():
    # SSM computes an ONCOMING TTC only for a vehicle driving on the opposite lane (overtaking),
    # which SUMO's drivers here never do: a head-on car in the ego's lane is left to the
    # distance and collision rules
    log = one_step(30.0, ego_v=10.0, lead_v=10.0, lead_theta=math.pi)
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert np.isinf(ttc[0]) and np.isinf(hw[0]) and leader[0] == ""
    assert fp.agent_encounters(log).kind[0] == ""


def test_following_at_safe_gap_is_clean():
    log = make_log(straight(), [agent("lead", x0=lead_x(25.0), v=10.0)])
    r = ev.close_call(log)
    assert not r.fired
    _, hw, _ = fp.ttc_and_headway(log)
    np.testing.assert_allclose(hw, 2.5)


# ------------------------------------------------------------------------------------ discomfort
@pytest.mark.parametrize("jerk, fires", [(-5.5, True), (-5.0, False), (-4.9, False)])
def test_discomfort_braking_threshold(jerk, fires):
    ego = straight()
    ego[20, JERK] = jerk
    r = ev.discomfort_braking(make_log(ego))
    assert r.fired is fires
    assert r.value == pytest.approx(jerk)
    if fires:
        assert r.first_time == pytest.approx(2.0)


def test_discomfort_braking_ignores_nan_jerk():
    ego = straight()
    ego[:, JERK] = np.nan
    r = ev.discomfort_braking(make_log(ego))
    assert not r.fired and math.isnan(r.value)


# ------------------------------------------------------------------------------------ passiveness
def test_passiveness_fires_when_slower_and_behind():
    ref = straight(v=15.0)
    r = ev.passiveness(make_log(straight(v=9.0), reference=ref))
    assert r.fired and r.first_time == pytest.approx(DT)  # at t = 0 both are at the same place
    assert r.value == pytest.approx(6.0)


def test_passiveness_not_fired_when_only_4ms_slower():
    r = ev.passiveness(make_log(straight(v=11.0), reference=straight(v=15.0)))
    assert not r.fired and r.value == pytest.approx(4.0)


def test_passiveness_not_fired_when_slower_but_ahead():
    # ego starts 50 m ahead: after 5 s at 9 vs 15 m/s it is still 20 m ahead
    r = ev.passiveness(make_log(straight(v=9.0, x0=50.0), reference=straight(v=15.0)))
    assert not r.fired and math.isnan(r.value)


def test_passiveness_ignores_nan_reference_rows():
    ref = straight(v=10.0)
    ref[10:] = np.nan  # the log ended after 1 s
    ego = straight(v=10.0)
    ego[10:, 3] = 0.0  # the ego then stops (its position is irrelevant here)
    assert not ev.passiveness(make_log(ego, reference=ref)).fired


def test_passiveness_without_reference():
    r = ev.passiveness(make_log(straight(), reference=None))
    assert r == ev.EventResult(False, None, r.value, "no reference") and math.isnan(r.value)


# ------------------------------------------------------------------------------------ off-route
@pytest.mark.parametrize("offset, fires", [(9.9, False), (10.1, True), (-10.1, True)])
def test_off_route_threshold(offset, fires):
    r = ev.off_route(make_log(straight(y0=offset)))
    assert r.fired is fires
    assert r.value == pytest.approx(abs(offset))


def test_off_route_drift_first_time():
    ego = straight(n=51, v=10.0)
    ego[:, 1] = 4.0 * ego[:, 0] / 10.0  # 4 m of lateral drift per 10 m travelled (y = 10 at t = 2.5 s)
    r = ev.off_route(make_log(ego))
    assert r.fired and r.first_time == pytest.approx(2.6)


def test_empty_agent_table():
    log = make_log(straight())
    d, who = fp.min_agent_distance(log)
    assert np.isinf(d).all() and (who == "").all()
    assert not ev.collision(log).fired and not ev.close_call(log).fired
