"""The torch kinematic layer against closed forms and against sncosim.kinematics.rollout."""

import numpy as np
import pytest
import torch

from sncosim.fallback.feasibility import feasibility_failures
from sncosim.fallback.limits import COMFORT
from sncosim.kinematics import KinematicLimits, rollout
from sncosim.ml.kinematic_layer import kinematic_rollout
from sncosim.ml.model import ModelConfig
from sncosim.types import EgoState, VehicleParams

torch.set_num_threads(1)
DT = 0.1
LIM = KinematicLimits.from_vehicle(VehicleParams())


def _start(v=5.0, a=0.0, th=0.0):
    s = torch.zeros(1, 7, dtype=torch.float64)
    s[0, 2], s[0, 3], s[0, 4] = th, v, a
    return s


def test_constant_jerk_matches_discrete_closed_form():
    v0, a0, j, n = 5.0, 0.2, 0.5, 30
    out = kinematic_rollout(_start(v0, a0), torch.full((1, n), j, dtype=torch.float64),
                            torch.zeros(1, n, dtype=torch.float64), DT, LIM)[0].numpy()
    k = np.arange(n + 1)
    a = a0 + j * DT * k
    v = v0 + a0 * DT * k + j * DT**2 * k * (k - 1) / 2
    x = v0 * DT * k + a0 * DT**2 * k * (k - 1) / 2 + j * DT**3 * k * (k - 1) * (k - 2) / 6
    np.testing.assert_allclose(out[:, 4], a, atol=1e-12)
    np.testing.assert_allclose(out[:, 3], v, atol=1e-12)
    np.testing.assert_allclose(out[:, 0], x, atol=1e-12)
    np.testing.assert_allclose(out[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(out[:-1, 6], j, atol=1e-9)  # effective jerk recorded


def test_constant_curvature_matches_discrete_circle():
    v, kap, n = 8.0, 0.05, 40
    out = kinematic_rollout(_start(v), torch.zeros(1, n, dtype=torch.float64),
                            torch.full((1, n), kap, dtype=torch.float64), DT, LIM)[0].numpy()
    phi = kap * v * DT
    k = np.arange(n + 1)
    np.testing.assert_allclose(out[:, 2], phi * k, atol=1e-12)
    # x_n = v dt sum_{m<n} cos(m phi), y_n = v dt sum_{m<n} sin(m phi) (geometric sums)
    x = v * DT * np.sin(k * phi / 2) * np.cos((k - 1) * phi / 2) / np.sin(phi / 2)
    y = v * DT * np.sin(k * phi / 2) * np.sin((k - 1) * phi / 2) / np.sin(phi / 2)
    np.testing.assert_allclose(out[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(out[:, 1], y, atol=1e-9)
    # and the continuous circle of radius 1/kappa to first order in dt
    r = np.hypot(out[:, 0], out[:, 1] - 1 / kap)
    assert np.max(np.abs(r - 1 / kap)) < v * DT * 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_numpy_rollout_with_clipping(seed):
    rng = np.random.default_rng(seed)
    b, n = 6, 40
    jerk = rng.normal(0, 15, (b, n))  # often beyond max_jerk
    kappa = rng.normal(0, 0.4, (b, n))  # often beyond max_curvature
    starts = [EgoState(0.0, rng.normal(), rng.normal(), rng.normal(), abs(rng.normal(5, 8)), rng.normal(0, 2))
              for _ in range(b)]
    st = torch.tensor(np.stack([s.as_row() for s in starts]))
    out = kinematic_rollout(st, torch.tensor(jerk), torch.tensor(kappa), DT, LIM).numpy()
    for i, s in enumerate(starts):
        ref = rollout(s, jerk[i], kappa[i], DT, LIM).states
        np.testing.assert_allclose(out[i], ref, atol=1e-9)


def test_clipping_holds():
    n = 60
    jerk = torch.tensor([[50.0] * 20 + [-50.0] * 40, [-50.0] * 60], dtype=torch.float64)
    kappa = torch.full((2, n), 3.0, dtype=torch.float64)
    st = torch.tensor([[0, 0, 0, 20.0, 2.9, 0, 0], [0, 0, 0, 1.0, 0, 0, 0]], dtype=torch.float64)
    out = kinematic_rollout(st, jerk, kappa, DT, LIM).numpy()
    assert np.all(out[..., 3] >= 0.0) and np.all(out[..., 3] <= LIM.max_speed + 1e-12)
    assert np.all(out[..., 4] <= LIM.max_accel + 1e-12) and np.all(out[..., 4] >= -LIM.max_decel - 1e-12)
    assert np.all(np.abs(out[..., 5]) <= LIM.max_curvature + 1e-12)
    # the commanded jerk is clipped: |delta a| <= max_jerk dt, except where the speed hits 0 or the cap
    free = (out[:, 1:, 3] > 0) & (out[:, 1:, 3] < LIM.max_speed)
    da = np.abs(np.diff(out[..., 4], axis=1))
    assert np.all(da[free] <= LIM.max_jerk * DT + 1e-9)
    assert out[1, -1, 3] == 0.0  # came to rest and held, no reversing
    assert np.all(np.diff(out[1, :, 0]) >= -1e-12)


def test_gradients_flow_to_controls():
    j = torch.zeros(2, 10, requires_grad=True)
    k = torch.zeros(2, 10, requires_grad=True)
    st = torch.zeros(2, 7)
    st[:, 3] = 5.0
    out = kinematic_rollout(st, j, k, DT, LIM)
    (out[:, -1, 0] + out[:, -1, 1]).sum().backward()
    assert j.grad.abs().sum() > 0 and k.grad.abs().sum() > 0


RATE_LIM = ModelConfig().kinematic_limits  # a new model's decoder: the steering-rate clip on


def _random_plans(seed, b=8, n=40):
    rng = np.random.default_rng(seed)
    jerk = rng.normal(0, 3, (b, n))
    kappa = rng.normal(0, 0.08, (b, n))  # swings far faster than the steering actuator
    starts = [EgoState(0.0, rng.normal(), rng.normal(), rng.normal(), abs(rng.normal(8, 8)), rng.normal(0, 1))
              for _ in range(b)]
    return jerk, kappa, starts


@pytest.mark.parametrize("seed", [0, 1])
def test_rate_clip_equals_numpy_and_passes_the_fallbacks_checks(seed):
    jerk, kappa, starts = _random_plans(seed)
    st = torch.tensor(np.stack([s.as_row() for s in starts]))
    out = kinematic_rollout(st, torch.tensor(jerk), torch.tensor(kappa), DT, RATE_LIM).numpy()
    for i, s in enumerate(starts):
        ref = rollout(s, jerk[i], kappa[i], DT, RATE_LIM).states
        np.testing.assert_allclose(out[i], ref, atol=1e-9)
        fails = feasibility_failures(ref, DT, s, COMFORT)
        assert not fails["infeasible_curvature_rate"][0] and not fails["infeasible_steering_jerk"][0]
        assert not fails["infeasible_curvature"][0]
        # without the clip the same controls fail (the test's plans do need it)
        assert not LIM.clips_curvature_rate and RATE_LIM.clips_curvature_rate
        unclipped = feasibility_failures(rollout(s, jerk[i], kappa[i], DT, LIM).states, DT, s, COMFORT)
        assert unclipped["infeasible_curvature_rate"][0]


def test_rate_clip_leaves_a_feasible_plan_alone():
    """A clothoid-like ramp within the bound decodes exactly as without the clip."""
    s = EgoState(0.0, 0.0, 0.0, 0.0, 6.0, 0.0)
    kappa = np.clip(np.arange(40) * 0.5 * RATE_LIM.max_curvature_rate * DT, 0, 0.15)
    jerk = np.zeros(40)
    np.testing.assert_array_equal(rollout(s, jerk, kappa, DT, RATE_LIM).states, rollout(s, jerk, kappa, DT, LIM).states)


def test_rate_clip_follows_a_step_at_the_actuators_rate():
    """A step in the curvature command becomes a ramp of max_curvature_rate * dt per step at low
    speed, and of max_steering_jerk / v * dt at speed."""
    for v, rate in ((2.0, RATE_LIM.max_curvature_rate), (20.0, RATE_LIM.max_steering_jerk / 20.0)):
        s = EgoState(0.0, 0.0, 0.0, 0.0, v, 0.0)
        kappa = np.r_[np.zeros(5), np.full(35, 0.1)]
        k = rollout(s, np.zeros(40), kappa, DT, RATE_LIM).states[:, 5]
        steps = np.diff(k[:-1])
        np.testing.assert_allclose(steps[4:4 + 3], rate * DT, rtol=1e-9)
        assert np.all(steps >= -1e-15) and np.all(steps <= rate * DT * (1 + 1e-9))
        assert k[-1] == pytest.approx(min(0.1, rate * DT * 35))


def test_gradients_flow_through_the_rate_clip_and_stay_finite_at_rest():
    k = torch.full((2, 10), 0.01, requires_grad=True)
    st = torch.zeros(2, 7)
    st[0, 3] = 5.0  # one moving, one at rest (the steering-jerk bound divides by the speed)
    out = kinematic_rollout(st, torch.zeros(2, 10), k, DT, RATE_LIM)
    out[:, -1, 1].sum().backward()
    assert torch.isfinite(k.grad).all() and k.grad[0].abs().sum() > 0
