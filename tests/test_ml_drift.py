"""Lane keeping of the ML planner: lane-relative inputs, perturbations that move them consistently,
recovery targets, the lane-keeping metric, and the closed-loop micro-test on a road it never saw."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from sncosim.ml.drift import lane_keeping
from sncosim.ml.features import EGO_HEADING, EGO_LATERAL, FEATURE_FIELDS, Features, extract_features, lane_offset
from sncosim.ml.train import TrainConfig, perturb, recovery_keep
from sncosim.types import EgoState
from tests.test_ml_helpers import TINY_FEATURES, make_obs

torch.set_num_threads(1)
LANE_RELATIVE_CHECKPOINT = Path(__file__).resolve().parent.parent / "models" / "ml_lane_relative.pt"


def _shifted(obs, lateral, dtheta=0.0):
    """The same observation with the ego moved ``lateral`` m to its left and turned by ``dtheta``."""
    e = obs.ego
    c, s = np.cos(e.theta), np.sin(e.theta)
    ego = EgoState(e.time, e.x - s * lateral, e.y + c * lateral, e.theta + dtheta, e.v)
    return replace(obs, ego=ego)


@pytest.mark.parametrize("lateral,dtheta", [(0.0, 0.0), (0.7, 0.0), (-1.2, 0.05), (0.3, -0.1)])
def test_lane_offset_is_the_signed_lateral_offset_and_heading_error(lateral, dtheta):
    d, h = lane_offset(_shifted(make_obs(theta=0.4), lateral, dtheta))
    assert d == pytest.approx(lateral, abs=1e-9) and h == pytest.approx(dtheta, abs=1e-9)
    f = extract_features(_shifted(make_obs(theta=0.4), lateral, dtheta), TINY_FEATURES)
    assert f.ego.shape == (TINY_FEATURES.ego_dim,)
    assert f.ego[EGO_LATERAL] == pytest.approx(lateral, abs=1e-5)
    assert f.ego[EGO_HEADING] == pytest.approx(dtheta, abs=1e-6)


def test_legacy_features_have_three_ego_inputs():
    f = extract_features(make_obs(), replace(TINY_FEATURES, lane_relative=False, leader_inputs=False))
    assert f.ego.shape == (3,)


def test_perturbed_lateral_sign_matches_the_features_of_a_shifted_observation():
    """Rebuilding the features of an observation moved by exactly (dx, dy, dth) gives the same ego
    inputs as perturbing the original one's tensors by it."""
    obs = make_obs(theta=-0.6)
    base = {k: torch.from_numpy(getattr(Features.stack([extract_features(obs, TINY_FEATURES)]), k))
            for k in FEATURE_FIELDS}
    base["target"] = torch.zeros(1, 40, 4)
    for seed in range(5):
        gen = torch.Generator().manual_seed(seed)
        cfg = TrainConfig(perturb_prob=1.0, perturb_longitudinal_m=0.0)
        state = gen.get_state()
        out = perturb(base, cfg, gen)
        gen.set_state(state)
        torch.rand(1, generator=gen)  # the 'on' draw
        torch.rand(1, generator=gen)  # dx
        dy = float((torch.rand(1, generator=gen) * 2 - 1) * cfg.perturb_lateral_m)
        dth = float((torch.rand(1, generator=gen) * 2 - 1) * cfg.perturb_heading_rad)
        d, h = lane_offset(_shifted(obs, dy, dth))
        assert float(out["ego"][0, EGO_LATERAL]) == pytest.approx(d, abs=1e-4)
        assert float(out["ego"][0, EGO_HEADING]) == pytest.approx(h, abs=1e-5)


def test_recovery_keep_standing_car_stays_displaced_moving_car_returns():
    cfg = TrainConfig()
    t = torch.arange(1, 41) * 0.1
    moving = torch.stack([10.0 * t, 0 * t, 0 * t, 10.0 + 0 * t], dim=-1)[None]
    standing = torch.zeros(1, 40, 4)
    k_move = recovery_keep(moving, torch.tensor([10.0]), cfg)[0]
    k_stand = recovery_keep(standing, torch.tensor([0.0]), cfg)[0]
    assert torch.all(k_stand == 1.0)
    assert torch.all(torch.diff(k_move) <= 0) and k_move[0] > 0.95 and k_move[-1] == 0.0
    # back on the path after recovery_base_m + recovery_time_s * v = 25 m = 2.5 s
    assert float(k_move[24]) == 0.0 and float(k_move[22]) > 0.0


def test_lane_keeping_metric_on_a_known_offset():
    line = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    x = np.linspace(5, 60, 50)
    ego = np.stack([x, -0.4 + 0 * x, 0.01 + 0 * x], axis=-1)
    lk = lane_keeping(ego, line)
    assert lk.straight == 50 and lk.offset_mean_m == pytest.approx(-0.4) and lk.offset_abs_p95_m == pytest.approx(0.4)
    assert lk.heading_err_mean_rad == pytest.approx(0.01)
    near_corner = np.array([[95.0, 0.0, 0.0]])
    assert lane_keeping(near_corner, line).straight == 0


@pytest.mark.slow
def test_lane_relative_model_keeps_its_lane_on_a_fast_road_it_never_saw(tmp_path):
    """The drift micro-test: ``ml`` with models/ml_lane_relative.pt alone on the straight row of a
    generated one-lane grid at 22 m/s (seed 91, not a training network), 20 s closed loop. The
    default checkpoint (no lane-relative inputs) drifts away from the centre line and stays there
    (p95 0.96 m, -0.83 m after 20 s, heading -0.024 rad); this one swings out once (p95 0.63 m) and
    comes back (0.01 m after 20 s). The issue's target (p95 <= 0.3 m) is not reached yet: the bounds
    here are what it does now."""
    from sncosim.ml.drift import straight_scene
    from sncosim.planners.ml import MLPlanner
    from sncosim.runner.episode import run_episode

    ep = run_episode(straight_scene(tmp_path, 22.0, 91, 20.0), MLPlanner(LANE_RELATIVE_CHECKPOINT))
    lk = lane_keeping(ep.log.ego, ep.log.route_centerline)
    assert lk.straight > 150
    assert lk.offset_abs_p95_m <= 0.7, lk
    assert abs(lk.final_offset_m) <= 0.2, lk  # back on the centre line (the old model: -0.83 m)
    assert abs(lk.final_heading_err_rad) <= 0.03, lk
    assert ep.route_progress_m > 150.0  # it keeps driving (about 10 m/s on average)


def test_lane_offset_is_to_the_current_lane_not_the_route_line():
    """A car on the route's edge but in the lane to the left of the one the route line follows has
    offset 0 when it drives on that lane's centre (the route line would say +3.2 m)."""
    obs = make_obs(theta=0.3)
    on_l1 = replace(_shifted(obs, 3.2), ego_lane_id="L1")  # drives on the centre of the lane to the left
    d, h = lane_offset(on_l1)
    assert d == pytest.approx(0.0, abs=1e-9) and h == pytest.approx(0.0, abs=1e-9)
    d, _ = lane_offset(replace(_shifted(obs, 2.7), ego_lane_id="L1"))
    assert d == pytest.approx(-0.5, abs=1e-9)
    # an unknown lane falls back to the route centre line
    d, _ = lane_offset(replace(_shifted(obs, 0.8), ego_lane_id="nope"))
    assert d == pytest.approx(0.8, abs=1e-9)


def test_lane_offset_before_the_lane_start_uses_the_extended_first_segment():
    obs = make_obs(theta=0.0, x=0.0, y=0.0)
    lane = obs.lanes[0]
    short = replace(lane, centerline=np.array([[5.0, 0.0], [50.0, 0.0]]))
    o = replace(_shifted(obs, -0.6), lanes=(short, *obs.lanes[1:]))  # rear axle 5 m before the lane starts
    d, h = lane_offset(o)
    assert d == pytest.approx(-0.6, abs=1e-9) and h == pytest.approx(0.0, abs=1e-9)
