"""The fast ML planner step against its references.

- ``FastControls`` (numpy network) against the torch model's ``controls``, within 1e-5, on real
  observations from a SUMO scene and on hypothesis-generated feature inputs (max difference seen:
  1.9e-6 in network units on the SUMO scene, float32 rounding), and the planner's 4 s plan.
- ``sncosim.kinematics.rollout`` (speeds in a python loop, poses as running sums) against the plain
  step-by-step Euler loop it replaced, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sncosim.kinematics import KinematicLimits, rollout
from sncosim.ml.features import ATTR_DIM, FEATURE_FIELDS, POINT_DIM, extract_features
from sncosim.ml.model import FastControls, SafetyNetModel
from sncosim.planners.ml import DEFAULT_CHECKPOINT, MLPlanner
from sncosim.types import EgoState, VehicleParams
from tests.test_ml_helpers import TINY_FEATURES, TINY_MODEL, make_obs

torch.set_num_threads(1)
TOL = 1e-5  # network units (jerk m/s^3; kappa / kappa_scale)
LIM = KinematicLimits.from_vehicle(VehicleParams())


def _torch_controls(model: SafetyNetModel, arrays) -> tuple[np.ndarray, np.ndarray]:
    with torch.inference_mode():
        j, k = model.controls(*[torch.from_numpy(np.ascontiguousarray(a))[None] for a in arrays])
    return j[0].numpy(), k[0].numpy()


def _max_diff(model: SafetyNetModel, fast: FastControls, arrays) -> float:
    """Largest difference in network units, relative to the outputs' size where they exceed 1: two
    float32 summation orders differ by ~1e-7 of the magnitude (generated extreme inputs drive the
    session-21 checkpoint's curvature head to ~100 units, 1.8e-5 apart)."""
    j0, k0 = _torch_controls(model, arrays)
    j1, k1 = fast(*arrays)
    assert j1.dtype == np.float32 and j1.shape == j0.shape and k1.shape == k0.shape
    k0, k1 = k0 / model.cfg.kappa_scale, k1 / model.cfg.kappa_scale
    scale = max(1.0, float(np.abs(j0).max()), float(np.abs(k0).max()))
    return max(float(np.abs(j1 - j0).max()), float(np.abs(k1 - k0).max())) / scale


@pytest.fixture(scope="module")
def sumo_observations():
    """Observations of every car at the last step of a 3 s grid scene (as bench/ml_plan.py)."""
    from sncosim.ml.record import last_frame_observations

    _, out = last_frame_observations("scenarios/grid.toml")
    assert len(out) >= 20
    return out


def test_fast_controls_equal_torch_on_sumo_observations(sumo_observations):
    fast, ref = MLPlanner(), MLPlanner(fast=False)
    assert fast.fast is not None and ref.fast is None
    worst_controls, worst_states = 0.0, np.zeros(7)
    for obs in sumo_observations:
        f = extract_features(obs, fast.feature_cfg)
        worst_controls = max(worst_controls, _max_diff(fast.model, fast.fast, [getattr(f, n) for n in FEATURE_FIELDS]))
        a, b = fast.plan(obs).trajectory.states, ref.plan(obs).trajectory.states
        worst_states = np.maximum(worst_states, np.abs(a - b).max(axis=0))
    assert worst_controls < TOL  # seen: 1.9e-6
    # the plan's x y theta v a kappa jerk: 1e-5, the positions (jerk integrated three times over 4 s:
    # seen 1.1e-5 m; 1.5e-5 with session 32's checkpoint), the speed 2e-5 (twice integrated: seen 1.05e-5
    # with session 32's) and the effective jerk (where the acceleration clips, it is the 1e-6 difference
    # of the acceleration over dt: seen 1.0e-5, 5.4e-5 with session 32's) 1e-4
    assert np.all(worst_states < np.array([5, 5, 1, 2, 1, 1, 10]) * TOL), worst_states


def _feature_arrays(n_poly: int, n_pts: int, ego_dim: int):
    """Feature inputs of the shapes extract_features returns, values in its ranges; any masks
    (slot 0 always real, as extract_features guarantees; real polylines may have no real point)."""
    f32 = {"min_value": -1.0, "max_value": 1.0, "width": 32}
    return st.tuples(
        hnp.arrays(np.float32, (n_poly, n_pts, POINT_DIM), elements=st.floats(**f32)).map(
            lambda p: p * np.array([60.0, 60.0, 1.0, 1.0, 30.0, 1.0], dtype=np.float32)
        ),
        hnp.arrays(np.bool_, (n_poly, n_pts)),
        hnp.arrays(np.float32, (n_poly, ATTR_DIM), elements=st.floats(0.0, 1.0, width=32)).map(
            lambda a: a * np.float32(5.0)
        ),
        hnp.arrays(np.bool_, (n_poly,)).map(lambda m: np.concatenate([[True], m[1:]])),
        hnp.arrays(np.float32, (ego_dim,), elements=st.floats(**f32)).map(lambda e: e * np.float32(20.0)),
    )


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(3)
    model = SafetyNetModel(TINY_MODEL).eval()
    with torch.no_grad():  # the initialisation damps the head by 0.01: undo it so differences show
        model.head[-1].weight.mul_(100.0)
    return model, FastControls.from_model(model)


@settings(max_examples=60, deadline=None)
@given(arrays=_feature_arrays(TINY_FEATURES.num_polylines, TINY_FEATURES.points_per_polyline, TINY_MODEL.ego_dim))
def test_fast_controls_equal_torch_on_generated_features(tiny, arrays):
    model, fast = tiny
    assert _max_diff(model, fast, arrays) < TOL


@pytest.fixture(scope="module")
def shipped():
    pl = MLPlanner(DEFAULT_CHECKPOINT)
    return pl.model, pl.fast, pl.feature_cfg


@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_fast_controls_equal_torch_on_generated_features_shipped_model(shipped, data):
    model, fast, cfg = shipped
    arrays = data.draw(_feature_arrays(cfg.num_polylines, cfg.points_per_polyline, model.cfg.ego_dim))
    assert _max_diff(model, fast, arrays) < TOL


def test_fast_planner_on_a_hand_built_scene(tiny, tmp_path):
    from sncosim.ml.checkpoint import save_checkpoint

    model, _ = tiny
    p = tmp_path / "tiny.pt"
    save_checkpoint(p, model, TINY_FEATURES)
    obs = make_obs(theta=-0.4)
    a, b = MLPlanner(p).plan(obs).trajectory.states, MLPlanner(p, fast=False).plan(obs).trajectory.states
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


def _rollout_step_loop(start: EgoState, jerk, kappa, dt: float, limits: KinematicLimits) -> np.ndarray:
    """The step-by-step Euler loop sncosim.kinematics.rollout computed before (the reference)."""
    jerk, kappa = np.asarray(jerk, dtype=float), np.asarray(kappa, dtype=float)
    n = len(jerk)
    out = np.zeros((n + 1, 7))
    x, y, th, v, a = start.x, start.y, start.theta, start.v, start.a
    out[0] = [x, y, th, v, a, np.clip(start.kappa, -limits.max_curvature, limits.max_curvature), start.jerk]
    kc, jc = limits.max_curvature, limits.max_jerk
    lo_a, hi_a = -limits.max_decel, limits.max_accel
    for t in range(n):
        k = min(max(float(kappa[t]), -kc), kc)
        j = min(max(float(jerk[t]), -jc), jc)
        x_n = x + v * np.cos(th) * dt
        y_n = y + v * np.sin(th) * dt
        th_n = th + k * v * dt
        v_n = v + a * dt
        a_n = min(max(a + j * dt, lo_a), hi_a)
        if v_n <= 0.0:
            v_n, a_n = 0.0, max(a_n, 0.0)
        elif v_n >= limits.max_speed:
            v_n, a_n = limits.max_speed, min(a_n, 0.0)
        out[t, 5], out[t, 6] = k, (a_n - a) / dt
        x, y, th, v, a = x_n, y_n, th_n, v_n, a_n
        out[t + 1, :5] = [x, y, th, v, a]
    out[n, 5:] = out[n - 1, 5:] if n else out[0, 5:]
    return out


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(0, 45),
    state=st.tuples(
        st.floats(-1e4, 1e4),
        st.floats(-1e4, 1e4),
        st.floats(-10, 10),
        st.floats(0, 40),
        st.floats(-9, 4),
        st.floats(-1, 1),
        st.floats(-20, 20),
    ),
    seed=st.integers(0, 2**32 - 1),
    jerk_scale=st.sampled_from([0.1, 2.0, 20.0]),
)
@example(n=40, state=(10.0, -5.0, 0.3, 9.0, 0.2, 0.0, 0.0), seed=1, jerk_scale=0.1)  # no clip acts
@example(n=40, state=(10.0, -5.0, 0.3, 0.5, -2.0, 0.0, 0.0), seed=1, jerk_scale=0.1)  # comes to rest
def test_rollout_is_the_step_loop_bit_for_bit(n, state, seed, jerk_scale):
    rng = np.random.default_rng(seed)
    start = EgoState(3.0, state[0], state[1], state[2], state[3], a=state[4], kappa=state[5], jerk=state[6])
    jerk = rng.normal(0.0, jerk_scale, n)  # large ones clip jerk, acceleration, stop and cap the speed
    kappa = rng.normal(0.0, 0.3, n)
    got = rollout(start, jerk, kappa, 0.1, LIM)
    assert got.t0 == 3.0 and got.dt == 0.1
    np.testing.assert_array_equal(got.states, _rollout_step_loop(start, jerk, kappa, 0.1, LIM))
