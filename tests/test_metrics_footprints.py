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


def _depth_reference(box, road) -> float:
    """penetration_depth by its definition, against the whole road (no window)."""
    import shapely

    part = shapely.difference(box, road)
    if part.is_empty:
        return 0.0
    h = fp.PENETRATION_GRID_M
    x0, y0, x1, y1 = part.bounds
    gx, gy = np.meshgrid(np.arange(x0, x1 + h, h), np.arange(y0, y1 + h, h))
    gx, gy = gx.ravel(), gy.ravel()
    inside = shapely.intersects_xy(part, gx, gy)
    pts = np.concatenate([np.stack([gx[inside], gy[inside]], -1),
                          shapely.get_coordinates(shapely.segmentize(part, h))])
    return float(shapely.distance(shapely.points(pts), road).max())


def test_penetration_depth_on_a_window_of_the_road_equals_the_whole_road():
    """The depth is computed against the road near each box only (s19: on Monaco a cell spent 64 s
    here): boxes across a kerb corner, beside the road and far off it agree with the definition."""
    import shapely

    from sncosim.geometry import box_corners

    road = shapely.union_all([shapely.box(-200, -3.5, 200, 3.5), shapely.box(-3.5, -200, 3.5, 200),
                              shapely.Point(150, 60).buffer(20.0)])
    rng = np.random.default_rng(7)
    cx = np.concatenate([rng.uniform(-10, 10, 30), rng.uniform(20, 60, 10), [0.0, 120.0]])
    cy = np.concatenate([rng.uniform(-10, 10, 30), rng.uniform(5, 40, 10), [30.0, 110.0]])
    th = rng.uniform(-np.pi, np.pi, len(cx))
    boxes = shapely.polygons(box_corners(cx, cy, th, 4.5, 1.9))
    got = fp.penetration_depth(boxes, road)
    want = np.array([_depth_reference(b, road) for b in boxes])
    assert (got > 0).sum() >= 20 and got.max() > 15.0  # across kerbs and far off the road
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
