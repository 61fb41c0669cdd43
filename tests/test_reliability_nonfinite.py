"""Non-finite planner output: the fallback treats it as an infeasible proposal and picks a
candidate; without the fallback the scene is an error row; a NaN checkpoint is refused at load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sncosim.fallback import FallbackContext, decide, failed_checks
from sncosim.fallback.prediction import ConstantVelocityTurnRate
from sncosim.ml.checkpoint import CheckpointError, load_model, read_checkpoint, save_checkpoint
from sncosim.planners.base import PlannerInit, PlannerOutput
from sncosim.planners.fallback import FallbackPlanner
from sncosim.types import Observation, Trajectory
from tests import junction_microscenes as ms

ROOT = Path(__file__).resolve().parent.parent
CONTEXT = FallbackContext.build(ms.roadmap())


def _poisoned(traj: Trajectory, index: tuple, value: float) -> Trajectory:
    states = traj.states.copy()
    states[index] = value
    return Trajectory(t0=traj.t0, dt=traj.dt, states=states)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(step=st.integers(0, 30), column=st.integers(0, 6), value=st.sampled_from([np.nan, np.inf, -np.inf]))
def test_a_non_finite_proposal_is_replaced_by_a_finite_candidate(step, column, value):
    obs = ms.observation(v=10)
    proposal = ms.constant(obs)
    bad = _poisoned(proposal, (min(step, len(proposal.states) - 1), column), value)
    decision = decide(obs, bad, CONTEXT)
    assert decision.label in ("fallback", "emergency")
    assert "non_finite" in decision.failed_checks
    assert np.isfinite(decision.executed.states).all()


def test_failed_checks_on_a_batch_with_a_nan_trajectory_checks_the_finite_ones():
    obs = ms.observation(v=10)
    good = ms.constant(obs).states
    batch = np.stack([good, good.copy()])
    batch[1, 5, 0] = np.nan
    forecast = ConstantVelocityTurnRate().predict(obs.agents, len(good) - 1, 0.1)
    masks = failed_checks(batch, 0.1, obs, forecast, CONTEXT.config, CONTEXT.legality_map)
    assert masks["non_finite"].tolist() == [False, True]
    assert not any(masks[c][0] for c in masks)  # the finite one still passes every check


class _NaNPlanner:
    name = "nan"

    def initialize(self, init: PlannerInit) -> None:
        pass

    def plan(self, observation: Observation) -> PlannerOutput:
        return PlannerOutput(trajectory=_poisoned(ms.constant(observation), (3, 0), np.nan))


def test_fallback_wrapper_takes_over_from_a_nan_planner():
    fp = FallbackPlanner(_NaNPlanner())
    fp.initialize(PlannerInit(route=ms.route(), roadmap=ms.roadmap(), vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    out = fp.plan(ms.observation(v=10))
    assert out.decision.label in ("fallback", "emergency") and np.isfinite(out.trajectory.states).all()


def test_a_nan_planner_without_fallback_ends_the_scene_as_an_error_row(tmp_path, monkeypatch):
    from sncosim.planners import registry
    from sncosim.runner.cell import run_cell
    from sncosim.scenario import load_scenes
    from tests.test_cli_errors import GOOD, scenario

    scene = load_scenes(scenario(tmp_path, GOOD.replace("warmup_s = 5.0", "warmup_s = 1.0")
                                 .replace("duration_s = 2.0", "duration_s = 1.0")))[0]
    monkeypatch.setitem(registry.PLANNERS, "nan", lambda model=None: _NaNPlanner())
    row = run_cell(scene, "nan", tmp_path / "out")
    assert row["status"] == "error" and row["error"].startswith("NonFinitePlanError: planner nan returned"), row
    row = run_cell(scene, "nan+fallback", tmp_path / "out")  # the real SUMO scene runs on the fallback
    assert row["status"] == "ok" and row["fallback_fraction"] > 0.9 and row["cause_non_finite"] > 0, row


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_checkpoint_with_non_finite_weights_is_refused_at_load(tmp_path, value):
    model, fcfg, _ = load_model(ROOT / "models" / "ml_planner.pt")
    with torch.no_grad():
        next(p for p in model.parameters() if p.is_floating_point()).view(-1)[0] = value
    path = tmp_path / "diverged.pt"
    save_checkpoint(path, model, fcfg)
    assert read_checkpoint(path)["format"]  # the file itself is well-formed
    with pytest.raises(CheckpointError, match="holds NaN or inf"):
        load_model(path)
