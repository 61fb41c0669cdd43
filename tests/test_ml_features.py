"""Ego-centric feature extraction on hand-built observations."""

import numpy as np

from sncosim.ml.features import (
    ATTR_DIM,
    ATTR_KIND,
    ATTR_ON_ROUTE,
    ATTR_SIGNAL,
    ATTR_TYPE,
    EGO_GAP,
    EGO_LEAD_SPEED,
    LEADER_MIN_GAP_M,
    LEADER_RANGE_M,
    POINT_DIM,
    SIGNAL_CLASSES,
    FeatureConfig,
    extract_features,
    leader_ahead,
)
from tests.test_ml_helpers import TINY_FEATURES, make_obs


def test_shapes_dtypes_and_caps():
    cfg = FeatureConfig()
    f = extract_features(make_obs(), cfg)
    P, N = cfg.num_polylines, cfg.points_per_polyline
    assert f.points.shape == (P, N, POINT_DIM) and f.points.dtype == np.float32
    assert f.attrs.shape == (P, ATTR_DIM) and f.attrs.dtype == np.float32
    assert f.point_mask.shape == (P, N) and f.point_mask.dtype == bool
    assert f.poly_mask.shape == (P,) and f.poly_mask[0]
    sl = cfg.slots()
    assert f.poly_mask[sl["agents"]].sum() == 2
    assert f.poly_mask[sl["lanes"]].sum() == 2  # the far lane is beyond lane_radius
    assert f.poly_mask[sl["crosswalks"]].sum() == 1 and f.poly_mask[sl["stop_lines"]].sum() == 1
    assert f.poly_mask[sl["route"]].all()
    assert not f.points[~f.point_mask].any()  # padding is zero


def test_ego_frame_is_rear_axle_heading_x():
    f = extract_features(make_obs(theta=1.1, agent_ahead=12.0), FeatureConfig())
    np.testing.assert_allclose(f.points[0, -1, :4], [0, 0, 1, 0], atol=1e-5)  # ego now: origin, +x
    np.testing.assert_allclose(f.points[0, 0, :2], [-0.8 * 9 / 1.0 * 0.1 * 10, 0], atol=1e-4)  # 0.9 s back at 8 m/s
    a = FeatureConfig().slots()["agents"].start
    np.testing.assert_allclose(f.points[a, -1, :2], [12.0, 0.0], atol=1e-4)
    lane = FeatureConfig().slots()["lanes"].start
    assert np.allclose(f.points[lane, :, 1], 0.0, atol=1e-4)  # ego lane along the x axis
    assert f.points[lane, 0, 0] < 0 < f.points[lane, -1, 0]
    assert np.allclose(f.points[lane + 1, :, 1], 3.2, atol=1e-4)  # left lane at +y


def test_same_scene_rotated_gives_same_features():
    a = extract_features(make_obs(x=0, y=0, theta=0.0), TINY_FEATURES)
    b = extract_features(make_obs(x=-300, y=77, theta=2.5), TINY_FEATURES)
    np.testing.assert_allclose(a.points, b.points, atol=2e-4)
    np.testing.assert_array_equal(a.attrs, b.attrs)


def test_attributes_kind_route_signal():
    cfg = FeatureConfig()
    sl = cfg.slots()
    f = extract_features(make_obs(signal="r"), cfg)
    a = sl["agents"].start
    assert f.attrs[a, ATTR_KIND + 0] == 1 and f.attrs[a + 1, ATTR_KIND + 5] == 1  # car, pedestrian
    assert f.attrs[a, ATTR_TYPE + 1] == 1
    lane = sl["lanes"].start
    assert f.attrs[lane, ATTR_ON_ROUTE] == 1 and f.attrs[lane + 1, ATTR_ON_ROUTE] == 0
    red = ATTR_SIGNAL + SIGNAL_CLASSES.index("red")
    assert f.attrs[lane, red] == 1 and f.attrs[sl["stop_lines"].start, red] == 1
    g = extract_features(make_obs(signal="G"), cfg)
    assert g.attrs[lane, ATTR_SIGNAL + SIGNAL_CLASSES.index("go_priority")] == 1
    assert g.attrs[lane + 1, ATTR_SIGNAL + SIGNAL_CLASSES.index("none")] == 1


def test_nearest_agents_kept_under_cap():
    cfg = FeatureConfig(max_agents=1)
    f = extract_features(make_obs(n_agents=3, agent_ahead=20.0), cfg)
    a = cfg.slots()["agents"].start
    np.testing.assert_allclose(f.points[a, -1, :2], [20.0, 0.0], atol=1e-4)


def _route_chord_error(cfg, line, arc, s0) -> float:
    """Largest distance (m) of the true route within the feature window from the route polylines
    the features hold (ego at the route point s0, heading along the route)."""
    import dataclasses

    import shapely

    from sncosim.types import EgoState

    obs = make_obs()
    x, y = np.interp(s0, arc, line[:, 0]), np.interp(s0, arc, line[:, 1])
    i = min(int(np.searchsorted(arc, s0)), len(line) - 1)
    th = float(np.arctan2(*(line[i] - line[i - 1])[::-1]))
    route = dataclasses.replace(obs.route, centerline=line, arclength=arc)
    obs = dataclasses.replace(obs, ego=EgoState(10.0, x, y, th, 8.0), route=route, route_progress=s0)
    f = extract_features(obs, cfg)
    sl = cfg.slots()["route"]
    c, s = np.cos(th), np.sin(th)
    pieces = []
    for k in range(sl.start, sl.stop):
        if f.poly_mask[k]:
            p = f.points[k, f.point_mask[k], :2].astype(float)
            pieces.append(np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], -1))
    chords = shapely.MultiLineString(pieces)
    true = shapely.LineString(line)
    ss = np.arange(max(s0 - cfg.route_behind, 0), min(s0 + cfg.route_ahead, arc[-1]), 0.5)
    return max(chords.distance(true.interpolate(v)) for v in ss)


def test_route_pieces_follow_a_tight_turn_that_one_coarse_polyline_cuts():
    """Arterial J1's right turn (the ml planner cut its inside onto the kerb in every evaluation
    seed): one 10-point route polyline over 90 m cuts the turn by > 1.5 m, the 4 pieces by < 0.3 m."""
    from pathlib import Path

    from sncosim.roadmap import build_route
    from sncosim.sumo.network import load_roadmap

    net = Path(__file__).resolve().parent.parent / "networks" / "arterial" / "arterial.net.xml"
    route = build_route(load_roadmap(net), ("J1S_J1", "J1_J2", "J2_J3"))
    line, arc = np.asarray(route.centerline), np.asarray(route.arclength)
    turn = 150.0  # m: the side street is 150 m long
    one = FeatureConfig(route_polylines=1)
    coarse = max(_route_chord_error(one, line, arc, s) for s in (turn - 25, turn - 15, turn - 5))
    fine = max(_route_chord_error(FeatureConfig(), line, arc, s) for s in np.arange(turn - 60, turn + 10, 5.0))
    assert coarse > 1.5
    assert fine < 0.3


def test_route_pieces_stop_at_the_route_end():
    cfg = FeatureConfig()
    obs = make_obs()  # route 200 m, ego at 100 m: the window [90, 180] is inside
    f = extract_features(obs, cfg)
    sl = cfg.slots()["route"]
    assert f.poly_mask[sl].all()
    import dataclasses

    near_end = dataclasses.replace(obs, route_progress=185.0)
    g = extract_features(near_end, cfg)
    assert g.poly_mask[sl].tolist() == [True, True, False, False]  # pieces [175, 197.5] [197.5, 200]


def test_leader_gap_and_speed_from_the_box_in_the_ego_path():
    obs = make_obs(theta=0.7, agent_ahead=12.0)
    gap, speed = leader_ahead(obs)
    # agent centre 12 m ahead of the rear axle: its rear 12 - 2.25, the ego's front 4.8 - 1.0 ahead
    np.testing.assert_allclose([gap, speed], [12.0 - 2.25 - 3.8, 5.0], atol=1e-6)
    f = extract_features(obs, FeatureConfig())
    np.testing.assert_allclose(f.ego[[EGO_GAP, EGO_LEAD_SPEED]], [gap, speed], atol=1e-5)


def test_leader_ignores_agents_beside_or_behind_and_reports_none():
    from dataclasses import replace

    obs = make_obs(theta=0.0, agent_ahead=12.0, n_agents=1)
    car = obs.agents[0]
    beside = replace(car, y=car.y + 3.2)  # in the next lane: its box ends 2.3 m left of the route line
    assert leader_ahead(replace(obs, agents=(beside,))) == (LEADER_RANGE_M, 13.9)
    behind = replace(car, x=obs.ego.x - 8.0)
    assert leader_ahead(replace(obs, agents=(behind,))) == (LEADER_RANGE_M, 13.9)
    # a car mid lane change, its centre 2.3 m left but angled in: one corner reaches the ego's path
    angled = replace(car, y=car.y + 2.3, theta=-0.35)
    gap, _ = leader_ahead(replace(obs, agents=(angled,)))
    assert gap < LEADER_RANGE_M
    # overlapping boxes clip at LEADER_MIN_GAP_M
    assert leader_ahead(replace(obs, agents=(replace(car, x=obs.ego.x + 3.0),)))[0] == LEADER_MIN_GAP_M

