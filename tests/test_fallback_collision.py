"""Prediction (CTRV, lane following, ADE/FDE) and collision likelihood (boxes, RSS, TTC, headway)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sncosim.fallback.collision import CollisionConfig, collision_failures, rss_safe_distance
from sncosim.fallback.limits import RssParams
from sncosim.fallback.prediction import (
    ACCEL_PREDICT_S,
    ConstantVelocityTurnRate,
    JunctionLanes,
    LaneFollowing,
    bound_to_edge,
    displacement_errors,
    edge_band,
    make_predictor,
    speed_profile,
)
from sncosim.geometry import project_to_extended_polyline
from sncosim.types import Lane, Trajectory
from tests import junction_microscenes as ms

RM = ms.roadmap()
# ad-rss-lib's suggested values for the ego (ρ 1 s, a_acc 3.5, b_min 4, b_max 8)
AD_RSS_EGO = RssParams(response_time=1.0, max_accel_response=3.5, min_brake_rear=4.0, max_brake_front=8.0)
CTRV = ConstantVelocityTurnRate()


def fails(obs, traj, predictor=CTRV):
    pred = predictor.predict(obs.agents, len(traj) - 1, traj.dt)
    out, first = collision_failures(traj.states[None], obs.vehicle, pred, CollisionConfig())
    return {k for k, v in out.items() if v[0]}, int(first[0])


def test_ctrv_straight_and_turning():
    a = ms.agent("A", 0.0, 0.0, v=10.0)
    p = CTRV.predict((a,), 40, 0.1)
    assert p.x[0, -1] == pytest.approx(40.0) and p.y[0, -1] == pytest.approx(0.0)
    hist = np.array([[0, 0, 0.5 * 0.1 * k, 10.0] for k in range(6)])  # turning at 0.5 rad/s
    turning = dataclasses.replace(a, history=hist, theta=hist[-1, 2])
    p = CTRV.predict((turning,), 20, 0.1)
    assert p.theta[0, -1] == pytest.approx(hist[-1, 2] + 0.5 * 2.0)
    r = 10.0 / 0.5
    assert np.hypot(p.x[0, -1] - p.x[0, 0], p.y[0, -1] - p.y[0, 0]) == pytest.approx(2 * r * np.sin(0.5), rel=1e-6)


def test_lane_following_branches_at_junctions():
    jx = ms.JUNCTION_X
    left = Lane(":j_0_1", ":j_0", 0, np.array([(jx - 6.4, 0.0), (jx, 2.0), (jx + 1.6, 8.0)]), 3.2, 13.89,
                    True, True, 15.0)
    rm = dataclasses.replace(RM, lanes={**RM.lanes, ":j_0_1": left},
                             successors={**RM.successors, "e_0": (":j_0_0", ":j_0_1"), ":j_0_1": ("n2_0",)})
    a = ms.agent("A", jx - 20.0, 0.3, v=10.0)
    p = LaneFollowing(rm).predict((a,), 40, 0.1)
    assert len(p.agent_ids) == 2 and p.probability.sum() == pytest.approx(1.0)
    ends = sorted(zip(p.x[:, -1], p.y[:, -1]), key=lambda e: e[1])
    assert ends[0][1] == pytest.approx(0.0, abs=1e-6) and ends[0][0] == pytest.approx(jx + 20.0, abs=0.1)
    assert ends[1][1] > 10.0  # the left-turn branch goes north
    assert p.y[0, 0] == pytest.approx(0.3)  # starts at the agent's offset


def test_junction_lanes_follows_a_turning_vehicle_inside_the_junction_only():
    """A car turning left inside the junction at 1 rad/s: CTRV circles it back across the road it
    came from; ctrv_junction keeps it on its connection to n2_0. On a normal lane, within its edge, it is CTRV's."""
    jx = ms.JUNCTION_X
    hist = np.array([[jx - 3.0, 0.4, 0.1 * k - 0.4, 8.0] for k in range(5)])  # (x, y, theta, v), 1 rad/s
    turning = dataclasses.replace(ms.agent("T", jx - 3.0, 0.4, theta=0.0, v=8.0, lane_id=":j_2_0"), history=hist)
    junction = make_predictor("ctrv_junction", RM)
    assert isinstance(junction, JunctionLanes) and junction.name == "ctrv_junction"
    p = junction.predict((turning,), 40, 0.1)
    c = CTRV.predict((turning,), 40, 0.1)
    assert len(p.agent_ids) == 1
    assert p.x[0, -1] == pytest.approx(jx + ms.LANE_W / 2, abs=0.05) and p.y[0, -1] > 20.0  # north on n2_0
    assert p.theta[0, -1] == pytest.approx(np.pi / 2, abs=1e-6) and c.theta[0, -1] == pytest.approx(4.0)
    assert np.hypot(c.x[0, -1] - p.x[0, -1], c.y[0, -1] - p.y[0, -1]) > 15.0
    drifting = dataclasses.replace(turning, lane_id="e_0", x=jx - 50.0, y=0.0,
                                   history=np.array([[jx - 50.0, 0.0, 0.0005 * k, 8.0] for k in range(5)]))
    q, r = junction.predict((drifting,), 40, 0.1), CTRV.predict((drifting,), 40, 0.1)
    assert np.array_equal(q.x, r.x) and np.array_equal(q.y, r.y) and np.array_equal(q.theta, r.theta)


def _yawing(agent_id, x, y, theta, yaw_rate, v, lane_id):
    """A vehicle at (x, y) whose last 0.4 s of heading history turn at ``yaw_rate`` rad/s."""
    hist = np.array([[x, y, theta + yaw_rate * 0.1 * (k - 4), v] for k in range(5)])
    return dataclasses.replace(ms.agent(agent_id, x, y, theta=theta, v=v, lane_id=lane_id), history=hist)


def _cut_in_forecast(obs, gap_m=6.0, v=10.2, lateral_m=ms.LANE_W, merge_s=1.5, steps=40, dt=0.1):
    """A car ``lateral_m`` to the ego's left, its rear bumper ``gap_m`` ahead of the ego's front, driving
    straight at ``v`` and sliding into the ego's lane over ``merge_s`` (a lateral move of its own)."""
    from sncosim.fallback.prediction import AgentForecast

    t = dt * np.arange(steps + 1)
    x = obs.vehicle.front_from_rear_axle + obs.ego.x + gap_m + 2.25 + v * t
    y = lateral_m * np.clip(1.0 - t / merge_s, 0.0, 1.0)
    one = np.ones(1)
    zeros = np.zeros((1, steps + 1))
    return AgentForecast(("C",), np.zeros(1, int), x[None], y[None], zeros, zeros + v,
                         4.5 * one, 1.8 * one, one, np.zeros(1, bool), np.zeros(1, bool), dt)


def test_a_cut_in_is_judged_from_its_gap_now_not_as_a_new_violation():
    """s29, stress intersection (dev seed 2): a car cutting in 6 m ahead at about the ego's speed broke
    the RSS distance and the headway the moment it entered the ego's corridor, a relation that had no
    value "now", so every plan but maximum braking failed and the layer emergency-braked (passiveness
    and discomfort braking). Judged from its gap now along the ego's heading, keeping speed or easing
    off passes; closing in on it fails; the ego's own lane change into the same short gap fails too."""
    obs = ms.observation(v=10.0)
    cut_in = _cut_in_forecast(obs)
    def fails(plan, forecast):
        return {k for k, m in collision_failures(plan.states[None], obs.vehicle, forecast)[0].items() if m[0]}

    assert fails(ms.constant(obs), cut_in) == set()
    assert fails(ms.constant(obs, a0=-1.5), cut_in) == set()
    assert {"unsafe_distance", "headway"} <= fails(ms.constant(obs, a0=1.5), cut_in)
    # the same car driving straight on in the next lane, and the ego moving over behind it
    beside = _cut_in_forecast(obs, lateral_m=ms.LANE_W, merge_s=1e9)
    beside = dataclasses.replace(beside, y=np.full_like(beside.y, ms.LANE_W))
    change = ms.constant(obs).states.copy()
    k = np.arange(len(change))
    change[:, 1] = ms.LANE_W * np.clip(k / 15.0, 0.0, 1.0)
    change[1:, 2] = np.arctan2(np.diff(change[:, 1]), np.diff(change[:, 0]))
    assert "unsafe_distance" in fails(Trajectory(0.0, 0.1, change), beside)


def test_a_lane_change_is_predicted_on_its_own_edge_not_into_the_oncoming_lane():
    """s25, arterial J3: CTRV carried an oncoming car's move into its leftmost lane on across the centre
    line into the ego's lane 3 s ahead (the layer slowed the ego from 8 to 4 m/s); SUMO never moves a
    vehicle off its edge between junctions, so ctrv_junction keeps the box on the edge, at the lane's heading."""
    oncoming = _yawing("O", 250.0, ms.LANE_W, np.pi, 0.15, 10.0, "w_0")  # westbound on w, turning towards e
    q, r = make_predictor("ctrv_junction", RM).predict((oncoming,), 40, 0.1), CTRV.predict((oncoming,), 40, 0.1)
    assert r.y[0, -1] < 0.0  # CTRV: in the ego's lane
    inside = ms.LANE_W - ms.LANE_W / 2 + oncoming.width / 2  # the box's edge on the centre line
    assert q.y[0].min() == pytest.approx(inside) and np.all(q.y[0] >= inside - 1e-9)
    assert q.theta[0, -1] == pytest.approx(np.pi)
    obs = ms.observation(v=10.0, x=200.0)  # the ego eastbound on e_0, meeting it
    plan = ms.constant(obs).states
    assert collision_failures(plan[None], obs.vehicle, r)[0]["collision_agent"][0]
    assert not collision_failures(plan[None], obs.vehicle, q)[0]["collision_agent"][0]


def test_a_cut_in_within_the_edge_is_still_predicted():
    """A car on the left lane of a two-lane edge turning right keeps CTRV's path into the right lane
    (the ego's); only beyond the edge's right side is it held back."""
    left_line = np.array([(-100.0, ms.LANE_W), (ms.JUNCTION_X - 10.0, ms.LANE_W)])
    two = dataclasses.replace(RM, lanes={**RM.lanes, "e_1": Lane("e_1", "e", 1, left_line,
                                                                 ms.LANE_W, 13.89, True, False, 150.0)},
                              edge_lanes={**RM.edge_lanes, "e": ("e_0", "e_1")})
    cut_in = _yawing("C", -50.0, ms.LANE_W, 0.0, -0.1, 10.0, "e_1")
    q, r = make_predictor("ctrv_junction", two).predict((cut_in,), 40, 0.1), CTRV.predict((cut_in,), 40, 0.1)
    kept = r.y[0] - cut_in.width / 2 >= -ms.LANE_W / 2  # CTRV's box still on the edge
    assert kept[:25].all() and not kept.all()
    assert np.allclose(q.x[0, kept], r.x[0, kept]) and np.allclose(q.y[0, kept], r.y[0, kept])
    assert q.y[0, 24] < ms.LANE_W / 2  # in the right lane 2.4 s ahead: the cut-in is predicted
    assert np.all(q.y[0] >= -ms.LANE_W / 2 + cut_in.width / 2 - 1e-9)


def _two_lane_edge():
    e_1 = Lane("e_1", "e", 1, np.array([(-100.0, ms.LANE_W), (ms.JUNCTION_X - 10.0, ms.LANE_W)]), ms.LANE_W, 13.89,
               True, False, 150.0)
    return dataclasses.replace(RM, lanes={**RM.lanes, "e_1": e_1}, edge_lanes={**RM.edge_lanes, "e": ("e_0", "e_1")})


def test_a_vehicle_realigning_in_its_lane_is_not_predicted_into_the_next_one():
    """s26, intersection W_in: a truck 0.2 m left of its lane's centre drifting back to it (SUMO's
    sublane alignment, heading -0.016 rad) was carried by CTRV's yaw rate 1.1 m into the ego's lane
    1.7 s ahead, and the layer braked the ego from 13.6 m/s into discomfort braking. Heading back towards
    its centre line, it is kept between its offset and the centre line."""
    two = _two_lane_edge()
    truck = dataclasses.replace(_yawing("T", -90.0, ms.LANE_W + 0.2, -0.016, -0.04, 14.0, "e_1"), length=7.1, width=2.4)
    q, r = make_predictor("ctrv_junction", two).predict((truck,), 40, 0.1), CTRV.predict((truck,), 40, 0.1)
    assert r.y[0, 17] - truck.width / 2 < ms.LANE_W / 2  # CTRV: over the lane line into e_0 1.7 s ahead
    assert np.all(q.y[0] >= ms.LANE_W - 1e-9) and np.all(q.y[0] <= ms.LANE_W + 0.2 + 1e-9)
    assert q.y[0, -1] == pytest.approx(ms.LANE_W) and q.theta[0, -1] == pytest.approx(0.0)


def test_a_lane_change_moving_away_from_its_centre_line_is_still_predicted():
    """The realigning rule holds only vehicles heading back to their own centre line: one right of its
    centre line moving further right (a lane change under way) keeps CTRV's path into the next lane."""
    two = _two_lane_edge()
    changing = _yawing("C", -50.0, ms.LANE_W - 0.5, -0.08, 0.0, 10.0, "e_1")
    q, r = make_predictor("ctrv_junction", two).predict((changing,), 40, 0.1), CTRV.predict((changing,), 40, 0.1)
    assert np.allclose(q.y[0, :20], r.y[0, :20]) and q.y[0, 19] < ms.LANE_W / 2


def test_a_vehicle_pulling_away_in_the_junction_is_predicted_to_accelerate_for_a_while():
    """s26, grid B1: a left-turner pulling away at 2 m/s^2 from 0.8 m/s in the junction ahead was predicted
    at 0.8 m/s for 4 s (in the ego's path throughout). Inside a junction it keeps its acceleration for
    ACCEL_PREDICT_S; before one it does not (a car accelerating towards its red light was predicted into
    the junction the ego crossed on green)."""
    t = 0.1 * np.arange(41)
    tau, speed = speed_profile(np.array([0.8, 0.8, 0.0, 0.8]), np.array([2.0, 0.5, 2.0, 2.0]), t,
                              may_accelerate=np.array([True, True, True, False]))
    ta = ACCEL_PREDICT_S
    assert 0.8 * tau[0, -1] == pytest.approx(0.8 * 4.0 + 2.0 * ta * (4.0 - ta / 2))
    assert speed[0, -1] == pytest.approx(0.8 + 2.0 * ta) and speed[0, 5] == pytest.approx(0.8 + 2.0 * 0.5)
    assert np.allclose(tau[1], t) and np.allclose(speed[1], 0.8)  # ordinary slow changes: constant speed
    assert np.allclose(speed[2], 0.0)  # a standing vehicle stays put until it moves
    assert np.allclose(tau[3], t)  # not allowed to: constant speed
    jx, h = ms.JUNCTION_X, 2 * ms.LANE_W
    pulling = dataclasses.replace(ms.agent("J", jx - h + 1.0, 0.0, v=0.8, lane_id=":j_0_0"), a=2.0)
    approaching = dataclasses.replace(ms.agent("K", jx - h - 30.0, 0.0, v=0.8, lane_id="e_0"), a=2.0)
    q = make_predictor("ctrv_junction", RM).predict((pulling, approaching), 40, 0.1)
    travel = q.x[:, -1] - q.x[:, 0]
    assert travel[0] == pytest.approx(0.8 * tau[0, -1], abs=1e-6) and travel[1] == pytest.approx(3.2)
    assert q.v[0, -1] == pytest.approx(0.8 + 2.0 * ta) and q.v[1, -1] == pytest.approx(0.8)


def test_a_vehicle_whose_centre_is_behind_its_junction_lane_is_predicted_along_it():
    """s26, arterial J3: SUMO reports a vehicle on the junction lane its front is on while its box
    centre is still behind that lane's start. Projected onto the lane it was 1.4 m off it (the distance to
    the start point) and predicted 1.3 m sideways into the ego beside it 0.1 s ahead: a one-step
    emergency stop. Measured along the lane's first segment, its offset is zero."""
    jx, h = ms.JUNCTION_X, 2 * ms.LANE_W
    entering = ms.agent("E", jx - h - 1.4, 0.0, theta=0.0, v=11.4, lane_id=":j_0_0")
    q = make_predictor("ctrv_junction", RM).predict((entering,), 40, 0.1)
    assert np.allclose(q.y, 0.0, atol=1e-9)
    assert q.x[0, 10] == pytest.approx(entering.x + 11.4, abs=1e-6)


def _shifting_junction():
    """The micro road's junction as SUMO builds a lane shift: two parallel connections on one internal
    edge ':k', the right one straight on y = 0, the left one from y = LANE_W to 2 LANE_W (3.2 m left)."""
    jx, h, w = ms.JUNCTION_X, 2 * ms.LANE_W, ms.LANE_W
    k0 = Lane(":k_0", ":k", 0, np.array([(jx - h, 0.0), (jx + h, 0.0)]), w, 13.89, True, True, 2 * h)
    k1 = Lane(":k_1", ":k", 1, np.array([(jx - h, w), (jx + h, 2 * w)]), w, 13.89, True, True, 2 * h)
    return dataclasses.replace(RM, lanes={**RM.lanes, ":k_0": k0, ":k_1": k1},
                               successors={**RM.successors, ":k_0": ("e2_0",)},
                               edge_lanes={**RM.edge_lanes, ":k": (":k_0", ":k_1")})


def test_a_vehicle_changing_lanes_inside_the_junction_is_also_forecast_along_the_lane_it_moves_to():
    """s30, stress intersection (development seed 2): a car cutting in from the left entered its junction
    lane, which shifts 3.2 m left, while SUMO went on sliding it right into the ego's connection. Followed
    along its own lane it was forecast to pull away from the ego's path; the layer kept the base plan and
    the ego ran into its side. Heading off its lane's path towards the right, it is now also forecast
    along the right-hand lane of its edge, and the ego's constant-speed plan behind it fails."""
    rm = _shifting_junction()
    jx, h, w = ms.JUNCTION_X, 2 * ms.LANE_W, ms.LANE_W
    lane_heading = np.arctan2(w, 2 * h)
    x0 = jx - h + 1.0
    on_lane = w + (x0 - (jx - h)) * np.tan(lane_heading)
    sliding = ms.agent("C", x0, on_lane - 0.1, theta=lane_heading - 0.08, v=8.0, lane_id=":k_1")
    aligned = ms.agent("C", x0, on_lane, theta=lane_heading, v=8.0, lane_id=":k_1")
    predictor = make_predictor("ctrv_junction", rm)
    p = predictor.predict((sliding,), 40, 0.1)
    assert len(p.agent_ids) == 2
    ends = sorted(p.y[:, -1])
    assert ends[0] == pytest.approx(0.0, abs=0.05) and ends[1] > 2 * w  # on the right-hand lane; on its own
    assert len(predictor.predict((aligned,), 40, 0.1).agent_ids) == 1
    obs = ms.observation(v=11.0, x=x0 - 14.0, agents=(sliding,))
    assert "collision_agent" in fails(obs, ms.constant(obs), predictor)[0]
    assert "collision_agent" not in fails(dataclasses.replace(obs, agents=(aligned,)), ms.constant(obs), predictor)[0]


def test_the_extended_projection_measures_points_beyond_the_ends_along_the_end_segments():
    line = np.array([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)])
    s, d, k = project_to_extended_polyline(np.array([(-2.0, 1.0), (5.0, -1.0), (11.0, 13.0)]), line)
    assert np.allclose(s, [-2.0, 5.0, 23.0]) and np.allclose(d, [1.0, -1.0, -1.0]) and list(k) == [0, 0, 1]


def test_lane_predictor_falls_back_to_ctrv_for_pedestrians():
    ped = ms.agent("P", 5.0, 5.0, theta=0.0, v=1.0, kind=ms.AgentKind.PEDESTRIAN, lane_id=":c0")
    p = make_predictor("lane", RM).predict((ped,), 10, 0.1)
    assert p.x[0, -1] == pytest.approx(6.0)
    with pytest.raises(ValueError):
        make_predictor("nope")


def test_displacement_errors_min_over_modes():
    a = ms.agent("A", 0.0, 0.0, v=10.0)
    p = CTRV.predict((a,), 10, 0.1)
    actual = np.stack([p.x[0], p.y[0] + 1.0], -1)
    err = displacement_errors(p, {"A": actual})
    assert err.ade == pytest.approx(1.0) and err.fde == pytest.approx(1.0)
    actual[6:] = np.nan  # agent vanished after 0.5 s
    actual[1:6, 1] = np.arange(1, 6) * 0.2
    err = displacement_errors(p, {"A": actual})
    assert err.ade == pytest.approx(0.6) and err.fde == pytest.approx(1.0)
    assert np.isnan(displacement_errors(p, {}).ade)


def test_head_on_collision():
    obs = ms.observation(v=10, agents=[ms.agent("O", 60.0, 0.0, theta=np.pi, v=10.0)])
    causes, first = fails(obs, ms.constant(obs))
    assert "collision_agent" in causes and 20 < first < 30
    safe = ms.observation(v=10, agents=[ms.agent("O", 60.0, ms.LANE_W, theta=np.pi, v=10.0, lane_id="w_0")])
    assert fails(safe, ms.constant(safe))[0] == set()  # oncoming in its own lane


def test_rear_end_moving_and_static():
    obs = ms.observation(v=10, agents=[ms.agent("L", 25.0, 0.0, v=3.0)])
    assert "collision_agent" in fails(obs, ms.constant(obs))[0]
    parked = ms.observation(v=10, agents=[ms.agent("S", 30.0, 0.0, v=0.0, stopped_for_s=30.0)])
    causes, _ = fails(parked, ms.constant(parked))
    assert "collision_static" in causes and "collision_agent" not in causes
    assert "collision_static" not in fails(parked, ms.constant(parked, a0=-3.0))[0]


def test_headway_and_distance_without_ttc():
    obs = ms.observation(v=10, agents=[ms.agent("L", 20.0 + 4.65, 0.0, v=10.0)])
    causes, _ = fails(obs, ms.constant(obs, a0=1.0))  # closes 8 m: 12 m gap at 14 m/s
    assert {"headway", "unsafe_distance"} <= causes and "ttc" not in causes
    assert fails(obs, ms.constant(obs))[0] == set()  # 20 m at 10 m/s


def test_oncoming_in_lane_is_the_box_checks_not_ttc():
    # SSM (the close-call metric) has no oncoming TTC: beyond the horizon's collision nothing fails;
    # within it the boxes do
    far = ms.observation(v=10, agents=[ms.agent("O", 100.0 + 2.4 + 2.25, 0.0, theta=np.pi, v=10.0)])
    assert fails(far, ms.constant(far)) == (set(), 41)
    near = ms.observation(v=10, agents=[ms.agent("O", 60.0, 0.0, theta=np.pi, v=10.0)])
    assert "ttc" not in fails(near, ms.constant(near))[0]


def test_ttc_and_headway_are_the_close_call_metrics_following_encounters():
    # a car 50 deg off the ego's heading (merging at an angle) 10 m ahead: the old corridor TTC counted
    # it (closing 10 - 8 cos 50 deg); SSM's following encounter needs |dth| < 45 deg
    angled = ms.observation(v=10, agents=[ms.agent("M", 14.0, 0.4, theta=np.radians(50), v=8.0)])
    assert not {"ttc", "headway"} & fails(angled, ms.constant(angled, a0=-4.0))[0]
    # a real follower 8 m ahead at 4 m/s slower: ttc
    slower = ms.observation(v=10, agents=[ms.agent("L", 8.0 + 4.65, 0.0, v=6.0)])
    assert "ttc" in fails(slower, ms.constant(slower))[0]


def test_cut_in_that_the_plan_resolves_passes():
    obs = ms.observation(v=10, agents=[ms.agent("C", 8.0 + 4.65, 0.0, v=10.0)])  # headway 0.8 s now
    assert "headway" in fails(obs, ms.constant(obs, a0=1.0))[0]
    assert fails(obs, ms.constant(obs, a0=-1.5))[0] == set()


def test_rss_formula():
    # ad-rss: v_r = v_f = 10, ρ = 1, a = 3.5, b_min = 4, b_max = 8
    expected = 10 + 0.5 * 3.5 + 13.5**2 / 8 - 100 / 16
    assert rss_safe_distance(10.0, 10.0, AD_RSS_EGO) == pytest.approx(expected)
    assert rss_safe_distance(0.0, 20.0, AD_RSS_EGO) == 0.0 or rss_safe_distance(0.0, 20.0, AD_RSS_EGO) >= 0.0


def test_being_rear_ended_is_not_the_egos_collision():
    follower = ms.agent("F", -12.0, 0.0, v=15.0)  # CTRV drives it through a slow ego
    obs = ms.observation(v=2.0, agents=(follower,))
    assert "collision_agent" not in fails(obs, ms.constant(obs))[0]


def test_a_car_closing_in_from_behind_is_never_the_egos_leader():
    """s33, intersection (development seeds): the ego slowing to 1.4 m/s for a queue, a car 45 m behind
    it in its lane at 13 m/s. The constant-speed forecast drives that car through the ego and out in
    front, where it counted as a leader 1-2 m ahead: every plan but the hardest stop failed headway.
    A car in the next lane that overtakes and cuts in is still judged (the cut-in tests)."""
    follower = ms.agent("F", -30.0, 0.0, v=13.0)
    obs = ms.observation(v=1.5, agents=(follower,))
    assert fails(obs, ms.constant(obs))[0] == set()
    beside = ms.observation(v=1.5, agents=(ms.agent("N", -30.0, ms.LANE_W, v=13.0, lane_id="e_1"),))
    ahead = ms.observation(v=1.5, agents=(ms.agent("L", 4.0 + 4.65, 0.0, v=0.5),))
    assert "headway" in fails(ahead, ms.constant(ahead, a0=0.5))[0]  # the same metric ahead still fails
    assert fails(beside, ms.constant(beside))[0] == set()


def test_changing_lanes_in_front_of_a_faster_car_is_the_egos_collision():
    """s26, arterial (the held-out matrix's last ml+fallback collision): a lane change into the gap in
    front of a faster car in the next lane was excused as that car running into the ego's rear. The
    exemption holds only for a follower that closed in itself (in line behind, or moving sideways at
    least as far as the ego did); a car that keeps its lane while the ego moves over is the ego's."""
    obs = ms.observation(v=8.0, agents=(ms.agent("F", -6.0, ms.LANE_W, v=14.0),))
    plan = ms.constant(obs)
    t = plan.dt * np.arange(len(plan))
    ramp = np.clip(t / 2.0, 0.0, 1.0)
    lateral = ms.LANE_W * ramp * ramp * (3.0 - 2.0 * ramp)  # into the car's lane over 2 s
    states = plan.states.copy()
    states[:, 1] = lateral
    states[:, 2] = np.arctan2(np.gradient(lateral, t), 8.0)
    change = dataclasses.replace(plan, states=states)
    assert "collision_agent" in fails(obs, change)[0]
    cutting_in = ms.observation(v=8.0, agents=(_yawing("C", -6.0, ms.LANE_W, -0.12, 0.0, 14.0, "e_0"),))
    assert "collision_agent" not in fails(cutting_in, ms.constant(cutting_in))[0]  # its move: not the ego's


def test_turning_in_front_of_a_crossing_car_is_the_egos_collision():
    """s27, stress grid: the ego turned right (heading 70 deg -> 0) into the lane of a red-light runner
    crossing from its left at 6.7 m/s and was caught from behind. In the ego's frame the runner's
    eastward drive was a sideways move towards it, so it passed as a follower closing in; a follower
    must already be heading the ego's way (within 60 deg) now. The same car coming up from behind in
    line (heading as the ego) still is not the ego's collision."""
    dt, v = 0.1, 4.4
    t = dt * np.arange(41)
    heading = np.radians(70.0) * (1.0 - np.clip(t / 1.5, 0.0, 1.0))
    x = np.concatenate([[0.0], np.cumsum(v * dt * np.cos(heading[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(v * dt * np.sin(heading[:-1]))])
    states = np.zeros((41, 7))
    states[:, 0], states[:, 1], states[:, 2], states[:, 3] = x, y, heading, v
    runner = ms.agent("R", -10.0, y[-1], theta=0.0, v=6.7)  # heading east in the lane the ego turns into
    obs = dataclasses.replace(ms.observation(v=v, agents=(runner,)),
                              ego=dataclasses.replace(ms.observation(v=v).ego, theta=heading[0]))
    turn = Trajectory(t0=0.0, dt=dt, states=states)
    assert "collision_agent" in fails(obs, turn)[0]
    behind = ms.agent("B", -8.0, 0.0, v=12.0)  # in line behind an ego driving straight
    straight = ms.observation(v=v, agents=(behind,))
    assert "collision_agent" not in fails(straight, ms.constant(straight))[0]


def test_a_vehicle_running_into_a_stopped_ego_is_a_collision_but_a_pedestrian_and_ttc_are_not():
    """s28: a stop is no refuge from a vehicle whose forecast runs into it (a turning bus's sweep hit
    the ego the layer had stopped in it: that stop had passed as collision-free, being hit at rest
    not being the ego's fault). A pedestrian walking into the stopped ego still does not count (the ego
    can do nothing about it), and TTC is only the moving ego's."""
    oncoming = ms.agent("O", 20.0, 0.0, theta=np.pi, v=8.0)
    obs = ms.observation(v=0.0, agents=(oncoming,))
    causes, first = fails(obs, ms.constant(obs))
    assert causes == {"collision_agent"} and 15 <= first <= 25  # 20 m minus the boxes' 4.8 m at 8 m/s
    walker = ms.agent("P", 6.0, 0.0, theta=np.pi, v=1.4, kind=ms.AgentKind.PEDESTRIAN, length=0.5, width=0.5)
    obs = ms.observation(v=0.0, agents=(walker,))
    assert fails(obs, ms.constant(obs))[0] == set()


def test_creeping_into_a_car_that_stands_still_is_the_egos_collision():
    """Below MIN_SPEED the ego is at rest for being hit, not for what it runs into: speed keeping at
    0.05 m/s crept into the stopped car ahead (s23: 10 of ml+fallback's 16 held-out collisions).
    Creeping closer than 25 cm (the box margin) fails; holding still where it is never does."""
    front = 1.4 + 2.4 + 2.25  # m: the ego's front bumper (rear axle at 0) plus the car's half length
    for stopped_for in (0.5, 30.0):  # a car that just stopped (an agent) and a static obstacle
        queue = ms.agent("Q", front + 0.40, 0.0, v=0.0, stopped_for_s=stopped_for)
        obs = ms.observation(v=0.05, agents=(queue,))
        assert obs.vehicle.length == 4.8 and obs.vehicle.center_from_rear_axle == 1.4 and queue.length == 4.5
        causes, first = fails(obs, ms.constant(obs))  # 0.2 m in 4 s: within 25 cm after 0.15 m, at 3 s
        assert causes & {"collision_agent", "collision_static"} and 25 <= first <= 35
        # the same creep that ends 30 cm short passes, and so does holding still 3 cm behind the car
        far = ms.observation(v=0.05, agents=(dataclasses.replace(queue, x=front + 0.50),))
        assert fails(far, ms.constant(far))[0] == set()
        close = ms.observation(v=0.0, agents=(dataclasses.replace(queue, x=front + 0.03),))
        assert fails(close, ms.constant(close))[0] == set()
    # a car that comes up from behind the creeping ego still is not its collision
    follower = ms.agent("F", -8.0, 0.0, v=6.0)
    obs = ms.observation(v=0.05, agents=(follower,))
    assert not fails(obs, ms.constant(obs))[0] & {"collision_agent", "collision_static"}


@settings(max_examples=60, deadline=None)
@given(y=st.floats(-1.0, 1.0), theta=st.floats(-0.3, 0.3), yaw=st.floats(-0.4, 0.4), v=st.floats(0.5, 25.0),
       length=st.floats(3.0, 14.0), curved=st.booleans())
def test_edge_bounding_on_straight_lanes_in_one_pass_is_bound_to_edge(y, theta, yaw, v, length, curved):
    """The one-pass path for straight lanes gives bound_to_edge's poses (the per-agent reference, which
    projects onto the polyline); a lane bent at one vertex takes the reference path itself."""
    line = np.array([(-100.0, 0.0), (0.0, 0.0), (100.0, 8.0 if curved else 0.0)])
    lane = Lane("e_0", "e", 0, line, ms.LANE_W, 13.89, True, False, 200.0)
    rm = dataclasses.replace(RM, lanes={**RM.lanes, "e_0": lane})
    agent = dataclasses.replace(_yawing("A", -40.0, y, theta, yaw, v, "e_0"), length=length)
    got = make_predictor("ctrv_junction", rm).predict((agent,), 40, 0.1)
    ref = CTRV.predict((agent,), 40, 0.1)
    x, yy, th = bound_to_edge(ref.x[0], ref.y[0], ref.theta[0], line, edge_band(rm, "e_0"), length / 2, agent.width / 2)
    assert np.allclose(got.x[0], x, atol=1e-9) and np.allclose(got.y[0], yy, atol=1e-9)
    assert np.allclose(np.cos(got.theta[0] - th), 1.0, atol=1e-12)


def test_a_car_crossing_at_60_deg_into_the_side_of_a_stopped_ego_is_not_a_follower():
    """s28, stress grid: stopped in a left turn 59.6 deg off a red-light runner's heading, the ego was
    hit in the side by the runner coming up from behind-right; within 60 deg the runner passed as a
    follower and every stop looked collision-free. A follower heads within 45 deg of the ego now (the
    close-call metric's following encounter); one in line behind the stopped ego still is not its
    collision."""
    theta = 1.5708 + 1.04  # the ego's heading, 59.6 deg left of the runner's (north)
    runner = ms.agent("R", -2.8, -16.3, theta=1.5708, v=6.0)
    obs = dataclasses.replace(ms.observation(v=0.0, agents=(runner,)),
                              ego=dataclasses.replace(ms.observation(v=0.0).ego, theta=theta))
    assert "collision_agent" in fails(obs, ms.constant(obs))[0]
    behind = ms.agent("B", -8.0 * np.cos(theta), -8.0 * np.sin(theta), theta=theta - 0.3, v=6.0)
    obs = dataclasses.replace(ms.observation(v=0.0, agents=(behind,)),
                              ego=dataclasses.replace(ms.observation(v=0.0).ego, theta=theta))
    assert "collision_agent" not in fails(obs, ms.constant(obs))[0]


def test_lane_paths_start_at_their_lane_measured_on_the_geometry():
    """s28: a lane path is led in by the lanes behind its lane (a bus's back bumper is still on them);
    arc length 0 stays at the start of the lane's own centre line even where a lane's stated length
    differs from its centre line's (netconvert's lengths do, up to 4 m on Monaco's internal lanes).
    The left turn ':j_3_0' is led in by ':j_2_0' and 'e_0'."""
    from sncosim.fallback.prediction import JunctionLanes

    lanes = dict(RM.lanes)
    lanes["e_0"] = dataclasses.replace(lanes["e_0"], length=lanes["e_0"].length + 3.0)  # stated longer
    predictor = JunctionLanes(dataclasses.replace(RM, lanes=lanes))
    (pts, arc), = predictor.lane_paths(":j_3_0")
    start = int(np.flatnonzero(np.all(np.isclose(pts, lanes[":j_3_0"].centerline[0]), axis=1))[0])
    assert arc[start] == pytest.approx(0.0, abs=1e-9)
    behind = float(np.hypot(*np.diff(np.concatenate([lanes["e_0"].centerline, lanes[":j_2_0"].centerline]),
                                       axis=0).T).sum())
    assert arc[0] == pytest.approx(-behind)
    assert np.all(np.diff(arc) > 0)
