"""decide() on micro-scenes: feasible, fallback (eq. 6), emergency."""

import numpy as np

from sncosim.fallback import ALL_CAUSES, FallbackConfig, FallbackContext, decide, failed_checks
from sncosim.fallback.prediction import ConstantVelocityTurnRate
from tests import junction_microscenes as ms

RM = ms.roadmap()
CONTEXT = FallbackContext.build(RM)


def _passes(obs, traj):
    pred = ConstantVelocityTurnRate().predict(obs.agents, len(traj) - 1, traj.dt)
    fails = failed_checks(traj.states[None], traj.dt, obs, pred, CONTEXT.config, CONTEXT.legality_map)
    return [k for k, v in fails.items() if v[0]]


def test_feasible_proposal_runs_unchanged():
    obs = ms.observation(v=10)
    p = ms.constant(obs)
    d = decide(obs, p, CONTEXT)
    assert d.label == "feasible" and d.failed_checks == () and d.executed is p and d.candidate_family == ""


def test_red_light_proposal_is_replaced_by_a_legal_candidate():
    obs = ms.with_stop_line(ms.observation(v=10), "r", 40.0)
    p = ms.constant(obs)
    d = decide(obs, p, CONTEXT)
    assert d.label == "fallback" and d.failed_checks == ("red_light",)
    assert d.candidate_family in ("stopping", "speed_keeping")
    assert d.executed.states.shape == p.states.shape
    assert _passes(obs, d.executed) == [] or set(_passes(obs, d.executed)) <= {"infeasible_jerk", "infeasible_accel"}


def test_selected_candidate_is_the_closest_feasible_one():
    obs = ms.observation(v=10)
    p = ms.constant(obs, a0=2.8)  # too hard an acceleration for comfort
    d = decide(obs, p, CONTEXT)
    assert d.label == "fallback" and "infeasible_accel" in d.failed_checks
    assert d.candidate_family == "speed_keeping"
    assert d.executed.states[-1, 3] > 12.0  # the fastest comfortable speed-keeping, not a stop


def test_emergency_when_nothing_is_feasible():
    wrong_way = ms.agent("W", 14.0, 0.0, theta=np.pi, v=12.0)
    obs = ms.observation(v=10, agents=(wrong_way,))
    d = decide(obs, ms.constant(obs), CONTEXT)
    assert d.label == "emergency" and d.candidate_family == "emergency_stop"
    assert "collision_agent" in d.failed_checks
    assert d.executed.states[:, 4].min() < -4.05  # physical, not comfortable, braking
    assert set(d.failed_checks) <= set(ALL_CAUSES)


def test_lane_predictor_config():
    obs = ms.observation(v=10, agents=(ms.agent("L", 25.0, 0.0, v=3.0),))
    d = decide(obs, ms.constant(obs), FallbackContext.build(RM, FallbackConfig(predictor="lane")))
    assert d.label == "fallback" and "collision_agent" in d.failed_checks


def test_context_chooses_the_predictor_from_the_config():
    assert CONTEXT.predictor.name == "ctrv" and CONTEXT.legality_map.roadmap is RM
    assert FallbackContext.build(RM, FallbackConfig(predictor="lane")).predictor.name == "lane"
    assert FallbackContext.build(None).legality_map is None
