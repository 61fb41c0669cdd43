"""MLPlanner behind the Planner protocol (tiny random checkpoint, no SUMO)."""

import numpy as np
import pytest
import torch

from sncosim.ml.checkpoint import CheckpointError, save_checkpoint
from sncosim.ml.model import SafetyNetModel
from sncosim.planners.base import PLAN_DT_S, PLAN_HORIZON_STEPS, Planner, PlannerInit
from sncosim.planners.ml import MLPlanner
from sncosim.types import VehicleParams
from tests.test_ml_helpers import TINY_FEATURES, TINY_MODEL, make_obs

torch.set_num_threads(1)


@pytest.fixture()
def ckpt(tmp_path):
    torch.manual_seed(0)
    p = tmp_path / "tiny.pt"
    save_checkpoint(p, SafetyNetModel(TINY_MODEL), TINY_FEATURES)
    return p


def test_plans_a_feasible_trajectory_from_the_ego(ckpt):
    pl = MLPlanner(ckpt)
    assert isinstance(pl, Planner) and pl.name == "ml"
    obs = make_obs(theta=0.7)
    pl.initialize(PlannerInit(route=obs.route, roadmap=None, vehicle=VehicleParams(), dt=0.1, seed=0))
    out = pl.plan(obs)
    tr = out.trajectory
    assert tr.states.shape == (PLAN_HORIZON_STEPS + 1, 7) and tr.dt == PLAN_DT_S and tr.t0 == obs.time
    np.testing.assert_allclose(tr.states[0, :4], [obs.ego.x, obs.ego.y, obs.ego.theta, obs.ego.v])
    assert np.all(tr.states[:, 3] >= 0)
    assert np.all(np.abs(tr.states[:, 5]) <= VehicleParams().max_curvature + 1e-12)
    assert out.decision is None


def test_planner_matches_the_model_rollout(ckpt):
    """The numpy world-frame rollout of the planner equals the model's ego-frame decoder, moved."""
    from sncosim.ml.features import FEATURE_FIELDS, extract_features

    pl = MLPlanner(ckpt)
    obs = make_obs(theta=-0.4)
    tr = pl.plan(obs).trajectory.states
    f = extract_features(obs, TINY_FEATURES)
    with torch.no_grad():
        pred = pl.model(*[torch.from_numpy(getattr(f, n))[None] for n in FEATURE_FIELDS]).states[0].double().numpy()
    c, s = np.cos(obs.ego.theta), np.sin(obs.ego.theta)
    dx, dy = tr[:, 0] - obs.ego.x, tr[:, 1] - obs.ego.y
    np.testing.assert_allclose(np.stack([c * dx + s * dy, -s * dx + c * dy], -1), pred[:, :2], atol=2e-3)


def test_bad_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        MLPlanner(tmp_path / "missing.pt")
