"""decide() and FallbackPlanner on micro-scenes: feasible, fallback (eq. 6), emergency."""

import numpy as np

from sncosim.fallback import microscenes as ms
from sncosim.fallback.layer import ALL_CAUSES, FallbackConfig, FallbackPlanner, decide, evaluate
from sncosim.fallback.prediction import ConstantVelocityTurnRate
from sncosim.planners.base import Planner, PlannerInit, PlannerOutput
from sncosim.types import Observation

RM = ms.roadmap()


def _passes(obs, traj):
    pred = ConstantVelocityTurnRate().predict(obs.agents, len(traj) - 1, traj.dt)
    fails = evaluate(traj.states[None], traj.dt, obs, RM, FallbackConfig(), pred)
    return [k for k, v in fails.items() if v[0]]


def test_feasible_proposal_runs_unchanged():
    obs = ms.observation(v=10)
    p = ms.constant(obs)
    d = decide(obs, p, RM)
    assert d.label == "feasible" and d.failed_checks == () and d.executed is p and d.candidate_family == ""


def test_red_light_proposal_is_replaced_by_a_legal_candidate():
    obs = ms.with_stop_line(ms.observation(v=10), "r", 40.0)
    p = ms.constant(obs)
    d = decide(obs, p, RM)
    assert d.label == "fallback" and d.failed_checks == ("red_light",)
    assert d.candidate_family in ("stopping", "speed_keeping")
    assert d.executed.states.shape == p.states.shape
    assert _passes(obs, d.executed) == [] or set(_passes(obs, d.executed)) <= {"infeasible_jerk", "infeasible_accel"}


def test_selected_candidate_is_the_closest_feasible_one():
    obs = ms.observation(v=10)
    p = ms.constant(obs, a0=2.8)  # too hard an acceleration for comfort
    d = decide(obs, p, RM)
    assert d.label == "fallback" and "infeasible_accel" in d.failed_checks
    assert d.candidate_family == "speed_keeping"
    assert d.executed.states[-1, 3] > 12.0  # the fastest comfortable speed-keeping, not a stop


def test_emergency_when_nothing_is_feasible():
    wrong_way = ms.agent("W", 14.0, 0.0, theta=np.pi, v=12.0)
    obs = ms.observation(v=10, agents=(wrong_way,))
    d = decide(obs, ms.constant(obs), RM)
    assert d.label == "emergency" and d.candidate_family == "emergency_stop"
    assert "collision_agent" in d.failed_checks
    assert d.executed.states[:, 4].min() < -4.05  # physical, not comfortable, braking
    assert set(d.failed_checks) <= set(ALL_CAUSES)


def test_lane_predictor_config():
    obs = ms.observation(v=10, agents=(ms.agent("L", 25.0, 0.0, v=3.0),))
    d = decide(obs, ms.constant(obs), RM, FallbackConfig(predictor="lane"))
    assert d.label == "fallback" and "collision_agent" in d.failed_checks


class _Constant:
    """A base planner that always drives straight on at constant speed."""

    name = "const"

    def initialize(self, init: PlannerInit) -> None:
        self.init = init

    def plan(self, observation: Observation) -> PlannerOutput:
        return PlannerOutput(trajectory=ms.constant(observation))


def test_fallback_planner_wraps_any_planner():
    fp = FallbackPlanner(_Constant())
    assert isinstance(fp, Planner) and fp.name == "const+fallback"
    fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    assert fp.base.init.roadmap is RM and fp.roadmap is RM
    out = fp.plan(ms.observation(v=10))
    assert out.decision.label == "feasible" and out.trajectory is out.decision.executed
    out = fp.plan(ms.with_stop_line(ms.observation(v=10), "r", 30.0))
    assert out.decision.label in ("fallback", "emergency") and "red_light" in out.decision.failed_checks


def test_fallback_planner_remembers_a_full_stop_at_a_stop_sign():
    fp = FallbackPlanner(_Constant())
    fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    front = ms.VehicleParams().front_from_rear_axle
    stopped = ms.with_stop_line(ms.observation(v=0.0, x=20.0, history_v=0.0), "s", 20.0 + front + 1.0)
    fp.plan(stopped)
    assert fp._stopped == {"e_0"}
    rolling = ms.with_stop_line(ms.observation(v=2.0, x=20.5), "s", 20.0 + front + 1.0)
    out = fp.plan(rolling)
    assert "stop_sign" not in out.decision.failed_checks
    fp.plan(ms.observation(v=5.0, x=40.0))  # past the junction: memory cleared
    assert fp._stopped == set()
