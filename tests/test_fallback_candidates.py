"""Werling candidates: boundary conditions, count, feasibility in free driving, emergency stop."""

import numpy as np
import pytest

from sncosim.fallback import FallbackConfig, FallbackContext, failed_checks
from sncosim.fallback.candidates import EMERGENCY_MARGIN, emergency_profile, generate_candidates, quartic_speed, quintic
from sncosim.fallback.feasibility import feasibility_failures
from sncosim.fallback.limits import COMFORT, PHYSICAL
from sncosim.fallback.prediction import ConstantVelocityTurnRate
from sncosim.geometry import wrap_angle
from sncosim.types import EgoState, Observation
from tests import junction_microscenes as ms

RM = ms.roadmap()
T = np.arange(41) * 0.1


def test_quintic_and_quartic_boundary_conditions():
    s, sd, sdd, _ = quintic(1.0, 8.0, -0.5, np.array([30.0, 20.0]), np.array([5.0, 0.0]), 0.0, np.array([3.0, 4.0]), T)
    assert s[:, 0] == pytest.approx([1.0, 1.0]) and sd[:, 0] == pytest.approx([8.0, 8.0])
    assert sdd[:, 0] == pytest.approx([-0.5, -0.5])
    assert s[0, 30] == pytest.approx(30.0) and sd[0, 30] == pytest.approx(5.0)
    assert sdd[0, 30] == pytest.approx(0, abs=1e-9)
    assert s[1, 40] == pytest.approx(20.0) and sd[1, 40] == pytest.approx(0, abs=1e-9)
    assert s[0, 40] == pytest.approx(35.0)  # constant speed after T
    s, sd, sdd, _ = quartic_speed(0.0, 10.0, 1.0, np.array([4.0]), np.array([2.0]), T)
    assert sd[0, 0] == pytest.approx(10.0) and sdd[0, 0] == pytest.approx(1.0)
    assert sd[0, 20] == pytest.approx(4.0) and sdd[0, 20] == pytest.approx(0, abs=1e-9)
    assert sd[0, 40] == pytest.approx(4.0)


def _ego_offset():
    obs = ms.observation(v=8.0, y=0.6, theta=0.05, a=0.4)
    e = EgoState(**{**obs.ego.__dict__, "kappa": 0.01})
    return Observation(**{**obs.__dict__, "ego": e})


def test_every_candidate_starts_at_the_ego_state_and_returns_to_the_lane_centre():
    obs = ms.with_stop_line(_ego_offset(), "r", 60.0)
    obs = Observation(**{**obs.__dict__, "agents": (ms.agent("L", 40.0, 0.0, v=5.0),)})
    c, _ = generate_candidates(obs, 40, 0.1)
    S = c.states
    assert len(S) >= 50 and S.shape[1] == 41
    assert set(c.family) == {"speed_keeping", "distance_keeping", "stopping", "comfort_stop", "emergency_stop"}
    e = obs.ego
    assert np.abs(S[:, 0, 0] - e.x).max() < 1e-6 and np.abs(S[:, 0, 1] - e.y).max() < 1e-6
    assert np.abs(wrap_angle(S[:, 0, 2] - e.theta)).max() < 1e-3
    assert np.abs(S[:, 0, 3] - e.v).max() < 1e-6 and np.abs(S[:, 0, 4] - e.a).max() < 1e-6
    assert np.abs(S[:, 0, 5] - e.kappa).max() < 2e-3
    back = c.s_end - c.s0 >= c.lateral_length  # candidates that travel past their lateral return
    assert back.sum() >= 10
    assert np.abs(S[back, -1, 1]).max() < 1e-6  # on the centre line (y = 0)
    assert np.abs(S[back, -1, 2]).max() < 1e-6  # aligned with it
    assert np.abs(S[~back, -1, 1]).max() > 0.0


def test_stopping_candidates_end_at_rest_short_of_the_line():
    obs = ms.with_stop_line(ms.observation(v=8.0), "r", 40.0)
    c, _ = generate_candidates(obs, 40, 0.1)
    stop = c.states[c.family == "stopping"]
    bumper = stop[..., 0] + obs.vehicle.front_from_rear_axle
    short = stop[:, -1, 3] < 1e-6
    assert short.any()
    assert (bumper[short, -1] <= 40.0 + 1e-6).all()


def test_distance_keeping_targets_the_time_gap():
    lead = ms.agent("L", 30.0, 0.0, v=8.0)
    obs = ms.observation(v=8.0, agents=(lead,))
    c, _ = generate_candidates(obs, 40, 0.1)
    dk = c.states[c.family == "distance_keeping"]
    assert len(dk) == 24  # 4 T × 3 Δs × 2 lateral
    settled = dk[:9]  # T = 2, 3, 4 s (Werling's grid is T-major), first lateral option
    assert np.allclose(settled[:, -1, 3], 8.0, atol=1e-6)
    # Δs = 0: bumper gap D0 + τ·v = 5 + 8 = 13 m behind the leader's rear at t = 4 s
    gap = (30.0 - 2.25 + 8.0 * 4.0) - (settled[1::3, -1, 0] + obs.vehicle.front_from_rear_axle)
    assert np.allclose(gap, 13.0, atol=1e-6)


def test_at_least_one_candidate_is_feasible_in_free_driving():
    obs = _ego_offset()
    c, _ = generate_candidates(obs, 40, 0.1)
    pred = ConstantVelocityTurnRate().predict(obs.agents, 40, 0.1)
    fails = failed_checks(c.states, 0.1, obs, pred, FallbackConfig(), FallbackContext.build(RM).legality_map)
    bad = np.zeros(len(c.states), bool)
    for m in fails.values():
        bad |= m
    assert (~bad).sum() >= 1


def test_emergency_stop_stops_within_physical_limits():
    obs = ms.observation(v=15.0)
    c, _ = generate_candidates(obs, 40, 0.1)
    em = c.states[c.family == "emergency_stop"]
    f = feasibility_failures(em, 0.1, obs.ego, PHYSICAL)
    assert not any(v.any() for v in f.values())
    assert np.allclose(em[:, -1, 3], 0.0)
    assert em[:, :, 4].min() == pytest.approx(-EMERGENCY_MARGIN * PHYSICAL.max_decel, abs=1e-3)
    assert any(v.any() for v in feasibility_failures(em, 0.1, obs.ego, COMFORT).values())
    s, v, a, _ = emergency_profile(0.0, 15.0, 0.0, T)
    b = EMERGENCY_MARGIN * 8.0
    assert s[0, -1] == pytest.approx(15.0**2 / (2 * b) + 15.0 * 0.8 / 2, rel=0.15)  # ≈ v²/2b + ramp delays


def test_footprint_legality_by_arc_length_matches_every_state():
    """filters.footprint_states_by_arc (one lateral profile sampled along arc length) gives the same
    verdicts as the per-(candidate, state) footprint check, on poses in the lane, near the kerb,
    off the lane and in the oncoming lane, with the collision metric's kerb (road_surface)."""
    import dataclasses

    from sncosim.fallback import FallbackConfig
    from sncosim.fallback.filters import screen_candidates
    from sncosim.fallback.legality_map import LegalityMap

    rm = ms.roadmap()
    rm = dataclasses.replace(rm, road_surface=rm.drivable_area)
    lmap = LegalityMap.build(rm, 0.5)
    cfg = FallbackConfig()
    rng = np.random.default_rng(3)
    n_failing = 0
    for y, th in [(0.0, 0.0), (-0.6, 0.0), (-0.62, -0.05), (1.8, 0.1), (3.2, 0.0), (2.5, -0.2)] + [
            (rng.uniform(-0.7, 3.6), rng.uniform(-0.3, 0.3)) for _ in range(10)]:
        obs = ms.observation(v=float(rng.uniform(0, 14)), y=y, theta=th)
        c, _ = generate_candidates(obs, 40, 0.1)
        by_arc = screen_candidates(c, 0.1, obs, cfg, lmap)
        per_state = screen_candidates(dataclasses.replace(c, arc=None), 0.1, obs, cfg, lmap)
        assert (by_arc.legal_ok == per_state.legal_ok).all()
        n_failing += int((~per_state.legal_ok & per_state.physical_ok).sum())
    assert n_failing > 0  # the poses do exercise failing footprints
