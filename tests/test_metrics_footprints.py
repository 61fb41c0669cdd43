"""The geometry the events measure (boxes, kerb, in-path TTC / headway) on hand-built episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sncosim.metrics import footprints as fp
from tests.episode_logs import AG_W, HALF_W, agent, lead_x, make_log, one_step, straight


def test_ttc_uses_closing_speed_along_ego_heading():
    ttc, _, _ = fp.ttc_and_headway(one_step(10.0, ego_v=10.0, lead_v=6.0))
    assert ttc[0] == pytest.approx(10.0 / 4.0)
    # leader faster than the ego: not closing, TTC undefined
    ttc, hw, _ = fp.ttc_and_headway(one_step(10.0, ego_v=10.0, lead_v=12.0))
    assert np.isinf(ttc[0]) and hw[0] == pytest.approx(1.0)


def test_headway_undefined_at_low_ego_speed():
    _, hw, leader = fp.ttc_and_headway(one_step(2.0, ego_v=fp.HEADWAY_MIN_SPEED_MPS * 0.9, lead_v=0.45))
    assert np.isinf(hw[0]) and leader[0] == "lead"


def test_leader_in_neighbour_lane_ahead_is_not_in_path():
    # car ahead, 30 cm lateral clearance from the ego's side (beyond the 20 cm path margin)
    y = HALF_W + AG_W / 2.0 + 0.30
    log = one_step(5.0, lead_y=y)
    ttc, hw, leader = fp.ttc_and_headway(log)
    assert np.isinf(ttc[0]) and np.isinf(hw[0]) and leader[0] == ""
    # 10 cm lateral clearance: inside the margin, it is the leader
    y = HALF_W + AG_W / 2.0 + 0.10
    assert fp.ttc_and_headway(one_step(5.0, lead_y=y))[2][0] == "lead"


def test_nearest_leader_is_chosen():
    near = agent("near", x0=lead_x(20.0), v=10.0)
    far = agent("far", x0=lead_x(40.0), v=10.0)
    _, hw, leader = fp.ttc_and_headway(make_log(straight(), [far, near]))
    assert (leader == "near").all()
    np.testing.assert_allclose(hw, 2.0)


def test_ttc_in_rotated_frame():
    # the same following situation rotated by 2 rad: identical TTC / headway
    th = 2.0
    ego = straight(n=1, v=10.0, theta=th)
    d = lead_x(14.0)
    lead = agent("lead", n=1, x0=d * math.cos(th), y0=d * math.sin(th), theta=th, v=0.0)
    route = np.array([[-100.0 * math.cos(th), -100.0 * math.sin(th)], [500.0 * math.cos(th), 500.0 * math.sin(th)]])
    ttc, hw, leader = fp.ttc_and_headway(make_log(ego, [lead], route=route))
    assert ttc[0] == pytest.approx(1.4) and hw[0] == pytest.approx(1.4) and leader[0] == "lead"


def test_min_agent_distance_without_agents():
    d, who = fp.min_agent_distance(make_log(straight()))
    assert np.isinf(d).all() and (who == "").all()


def test_road_boundary_clearance_none_without_drivable_area():
    assert fp.road_boundary_clearance(make_log(straight(), drivable=None)) is None
