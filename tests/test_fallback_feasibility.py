"""Dynamic feasibility: each limit on hand-built trajectories, positive and negative."""

import numpy as np
import pytest

from sncosim.fallback.feasibility import CAUSES, feasibility_failures
from sncosim.fallback.limits import COMFORT, PHYSICAL
from sncosim.types import KAPPA, EgoState, Trajectory
from tests import junction_microscenes as ms


def check_feasibility(trajectory: Trajectory, ego: EgoState, limits) -> tuple[str, ...]:
    """Names of the feasibility causes one trajectory fails (empty when feasible)."""
    fails = feasibility_failures(trajectory.states, trajectory.dt, ego, limits)
    return tuple(c for c in CAUSES if fails[c][0])


def test_constant_speed_is_feasible_under_both_presets():
    obs = ms.observation(v=10)
    traj = ms.constant(obs)
    assert check_feasibility(traj, obs.ego, COMFORT) == ()
    assert check_feasibility(traj, obs.ego, PHYSICAL) == ()


def test_comfort_is_tighter_than_physical():
    for f in ("max_lon_jerk", "max_accel", "max_decel", "max_lat_accel", "max_steering_jerk"):
        assert getattr(COMFORT, f) <= getattr(PHYSICAL, f)
    assert COMFORT.max_curvature == PHYSICAL.max_curvature  # the paper tightens only jerk / lon / lat


@pytest.mark.parametrize(
    "kwargs, steps, cause",
    [
        (dict(jerk=5.0), 4, "infeasible_jerk"),  # 5 > 4.13 (nuPlan), < 10 (physical)
        (dict(a0=2.8), 10, "infeasible_accel"),  # 2.8 > 2.4, < 3.0
        (dict(a0=-5.0), 10, "infeasible_accel"),  # braking 5 > 4.05, < 8
    ],
)
def test_longitudinal_limits(kwargs, steps, cause):
    obs = ms.observation(v=15)
    traj = ms.constant(obs, steps=steps, **kwargs)
    e = EgoState(**{**obs.ego.__dict__, "a": traj.states[0, 4]})
    assert check_feasibility(traj, e, COMFORT) == (cause,)
    assert check_feasibility(traj, e, PHYSICAL) == ()


def test_curvature_limit():
    obs = ms.observation(v=1.0)
    e = EgoState(**{**obs.ego.__dict__, "kappa": 0.25})
    traj = ms.constant(ms.observation(v=1.0), kappa=0.25)
    traj.states[0, KAPPA] = 0.25
    assert check_feasibility(traj, e, PHYSICAL) == ("infeasible_curvature",)
    ok = ms.constant(obs, kappa=0.15)
    ok.states[0, KAPPA] = 0.15
    assert check_feasibility(ok, e, PHYSICAL) == ()


def _with_kappa(v, kappa_series):
    obs = ms.observation(v=v)
    traj = ms.constant(obs, steps=len(kappa_series) - 1)
    traj.states[:, KAPPA] = kappa_series
    return obs, traj


def test_curvature_rate_is_dkappa_dt():
    obs, traj = _with_kappa(1.0, [0.0, 0.05, 0.05, 0.05])  # 0.5 1/(m s) > 0.153
    assert check_feasibility(traj, obs.ego, PHYSICAL) == ("infeasible_curvature_rate",)
    obs, traj = _with_kappa(1.0, [0.0, 0.01, 0.02, 0.03])  # 0.1 1/(m s)
    assert check_feasibility(traj, obs.ego, PHYSICAL) == ()


def test_steering_jerk_is_curvature_rate_times_speed():
    # dκ/dt = 0.1 1/(m s) at 20 m/s -> 2.0 1/s²: above comfort 1.93, below physical 2.13
    obs, traj = _with_kappa(20.0, [0.0, 0.01, 0.01, 0.01])
    assert check_feasibility(traj, obs.ego, COMFORT) == ("infeasible_steering_jerk",)
    assert check_feasibility(traj, obs.ego, PHYSICAL) == ()
    obs, traj = _with_kappa(10.0, [0.0, 0.01, 0.01, 0.01])  # 1.0 1/s²
    assert check_feasibility(traj, obs.ego, COMFORT) == ()


def test_lateral_acceleration():
    obs, traj = _with_kappa(10.0, [0.06] * 11)  # v²κ = 6 > 4.89, < 8
    assert check_feasibility(traj, obs.ego, COMFORT) == ("infeasible_lat_accel",)
    assert check_feasibility(traj, obs.ego, PHYSICAL) == ()


def test_not_at_ego_state():
    obs = ms.observation(v=10)
    traj = ms.constant(obs)
    moved = Trajectory(traj.t0, traj.dt, traj.states + np.array([1.0, 0, 0, 0, 0, 0, 0]))
    assert check_feasibility(moved, obs.ego, COMFORT) == ("not_at_ego_state",)
    slow = ms.constant(ms.observation(v=7.0))
    assert check_feasibility(slow, obs.ego, COMFORT) == ("not_at_ego_state",)
    near = Trajectory(traj.t0, traj.dt, traj.states + np.array([0.3, 0, 0, 0.5, 0, 0, 0]))
    assert check_feasibility(near, obs.ego, COMFORT) == ()


def test_reversing_is_infeasible():
    obs = ms.observation(v=1.0)
    traj = ms.constant(obs, steps=5)
    traj.states[3:, 3] = -0.5
    assert "infeasible_speed" in check_feasibility(traj, obs.ego, PHYSICAL)


def _braking_to_rest(decel: float, v0: float = 0.3):
    """Constant braking at ``decel`` (m/s²) from ``v0`` until the speed reaches 0, then at rest (a = 0)."""
    obs = ms.observation(v=v0)
    traj = ms.constant(obs, steps=20)
    s = traj.states
    v, x = v0, s[0, 0]
    for i in range(len(s)):
        s[i, 3], s[i, 4], s[i, 0] = v, (-decel if v > 0 else 0.0), x
        x += v * traj.dt
        v = max(v - decel * traj.dt, 0.0)
    e = EgoState(**{**obs.ego.__dict__, "a": s[0, 4]})
    return traj, e


def test_coming_to_rest_while_braking_is_not_a_jerk():
    # -0.6 m/s² to 0 in one 0.1 s step reads as 6 m/s³ (> 4.13), but the car stopped: nothing released the brake
    traj, e = _braking_to_rest(0.6)
    jumps = np.abs(np.diff(traj.states[:, 4])) / traj.dt
    assert jumps.max() > COMFORT.max_lon_jerk  # the finite difference does exceed the bound
    assert check_feasibility(traj, e, COMFORT) == ()


def test_the_same_jump_while_still_moving_is_a_jerk():
    traj, e = _braking_to_rest(0.6)
    stop = int(np.argmax(traj.states[:, 3] <= 0))
    traj.states[stop:, 3] = 0.05  # still rolling at 5 cm/s: the deceleration was released
    assert check_feasibility(traj, e, COMFORT) == ("infeasible_jerk",)
