"""The proposal_path family: the proposal's own path driven slower (candidates.proposal_path_candidates)."""

from __future__ import annotations

import junction_microscenes as ms
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from sncosim.fallback import FallbackConfig, FallbackContext, decide
from sncosim.fallback.candidates import PROPOSAL_PATH, proposal_path_candidates
from sncosim.fallback.decide import candidate_set

X, Y, V = 0, 1, 3


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # shapely on a path with repeated points at rest
@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 15.0), st.floats(-2.0, 1.5), st.floats(-0.15, 0.15), st.floats(-1.0, 1.0))
def test_candidates_stay_on_the_proposal_path_and_behind_its_end(v, a0, kappa, jerk):
    obs = ms.observation(v=v, a=a0)
    proposal = ms.constant(obs, jerk=jerk, kappa=kappa).states
    cands = proposal_path_candidates(proposal, obs, 0.1)
    moved = np.hypot(*np.diff(proposal[:, :2], axis=0).T).sum()
    if cands is None:  # a proposal shorter than 0.5 m, or one that stops sooner than every slower profile
        return
    path = shapely.LineString(proposal[:, :2])
    assert (cands.family == PROPOSAL_PATH).all()
    for states in cands.states:
        assert np.allclose(states[0, :2], proposal[0, :2])  # starts where the proposal (the ego) is
        assert shapely.distance(shapely.points(states[:, :2]), path).max() < 1e-6  # on the path
        assert (states[:, V] >= -1e-9).all()
        travelled = np.hypot(*np.diff(states[:, :2], axis=0).T).sum()
        assert travelled <= moved + 1e-6  # never past the proposal's last point


def test_no_path_to_slow_down_on():
    obs = ms.observation(v=0.0)
    assert proposal_path_candidates(ms.constant(obs).states, obs, 0.1) is None  # standing proposal
    bad = ms.constant(ms.observation(v=8.0)).states.copy()
    bad[5, X] = np.nan
    assert proposal_path_candidates(bad, ms.observation(v=8.0), 0.1) is None


def test_a_proposal_too_fast_for_a_slow_leader_is_slowed_on_its_own_path():
    """The proposal keeps 10 m/s towards a car at 3 m/s 30 m ahead (a close call in 3 s) on a path
    0.8 m left of the lane centre: the closest comfortable candidate brakes on that path; with the
    family switched off the winner returns to the lane centre instead."""
    obs = ms.observation(v=10.0, y=0.8, agents=(ms.agent("L", 30.0, 0.8, v=3.0),))
    proposal = ms.constant(obs)
    on = decide(obs, proposal, FallbackContext.build(ms.roadmap()))
    assert on.label == "fallback" and on.candidate_family == PROPOSAL_PATH, (on.label, on.candidate_family)
    assert np.abs(on.executed.states[:, Y] - 0.8).max() < 1e-6
    off = decide(obs, proposal, FallbackContext.build(ms.roadmap(), FallbackConfig(off=frozenset({PROPOSAL_PATH}))))
    assert off.candidate_family != PROPOSAL_PATH
    assert PROPOSAL_PATH not in set(candidate_set(obs, proposal, FallbackConfig(off=frozenset({PROPOSAL_PATH}))).family)


def test_a_proposal_heading_off_the_road_is_not_slowed_along_its_path():
    """A proposal that leaves the road (off_drivable) has a bad path, not a bad speed: slowing
    down on it would only stop short of the kerb, so the family is not generated and the winner
    returns to the lane."""
    obs = ms.observation(v=10.0)
    proposal = ms.constant(obs, kappa=-0.03)  # curves right, over the kerb within the horizon
    d = decide(obs, proposal, FallbackContext.build(ms.roadmap()))
    assert "off_drivable" in d.failed_checks
    assert d.label == "fallback" and d.candidate_family != PROPOSAL_PATH
