"""Closed-loop labelled states (sncosim.dagger): the learner drives a real SUMO scene, the idm
expert's plan from the same observation is the target, in the demonstrations' ego-frame layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sncosim.dagger import expert_target, jobs_for, label_scene
from sncosim.ml.dataset import SampleSet, concat_samples, load_cache, save_cache, split_by_scene
from sncosim.ml.features import FEATURE_FIELDS, Features
from sncosim.types import EgoState
from tests.test_matrix import scenario_file


def _obs(x: float, y: float, theta: float, v: float) -> EgoState:
    return EgoState(0.0, x, y, theta, v)


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-500, 500), y=st.floats(-500, 500), theta=st.floats(-math.pi, math.pi),
       v=st.floats(0.0, 25.0), lateral=st.floats(-3.0, 3.0))
def test_expert_target_is_the_plan_in_the_ego_frame(x, y, theta, v, lateral):
    """A plan that drives straight ahead at v with a constant lateral offset ``lateral`` (m, left
    positive) reads as x = v t, y = lateral, heading 0, speed v in the ego frame, whatever the pose."""
    t = np.arange(41) * 0.1
    c, s = math.cos(theta), math.sin(theta)
    states = np.zeros((41, 7))
    states[:, 0] = x + c * v * t - s * lateral * (t > 0)
    states[:, 1] = y + s * v * t + c * lateral * (t > 0)
    states[:, 2] = theta
    states[:, 3] = v
    tgt = expert_target(_obs(x, y, theta, v), states, 40)
    assert tgt.shape == (40, 4) and tgt.dtype == np.float32
    np.testing.assert_allclose(tgt[:, 0], v * t[1:], atol=2e-3)
    np.testing.assert_allclose(tgt[:, 1], lateral, atol=2e-3)
    np.testing.assert_allclose(tgt[:, 2], 0.0, atol=1e-5)
    np.testing.assert_allclose(tgt[:, 3], v, atol=1e-5)


def test_expert_target_holds_the_last_state_of_a_short_plan():
    states = np.zeros((11, 7))
    states[:, 0] = np.arange(11) * 1.0
    tgt = expert_target(_obs(0.0, 0.0, 0.0, 10.0), states, 40)
    assert tgt.shape == (40, 4)
    assert tgt[9, 0] == pytest.approx(10.0) and (tgt[10:, 0] == tgt[9, 0]).all()


def test_a_driven_scene_gives_labelled_states(tmp_path):
    """The shipped checkpoint drives a real (short) intersection scene; every 5th step is labelled
    with finite expert targets that start near the ego and have the checkpoint's feature layout."""
    from sncosim.planners.ml import MLPlanner

    path = scenario_file(tmp_path, "tiny", duration_s=3.0, warmup_s=5.0, egos=1)
    jobs = jobs_for([str(path)], (1,), str(MLPlanner().checkpoint_path), stride_steps=5)
    assert len(jobs) == 1
    sid, hours, arrays, err = label_scene(jobs[0])
    assert err == "" and arrays is not None, err
    assert sid == "dagger:tiny/000@1" and hours == pytest.approx(3.0 / 3600, rel=0.1)
    n = len(arrays["target"])
    assert n == 6  # steps 0, 5, ..., 25 of 30
    assert arrays["target"].shape == (n, 40, 4) and np.isfinite(arrays["target"]).all()
    assert (np.abs(arrays["target"][:, 0, :2]) < 3.0).all()  # the plan starts at the ego
    expected = MLPlanner().feature_cfg.ego_dim
    assert arrays["ego"].shape == (n, expected) and all(len(arrays[f]) == n for f in FEATURE_FIELDS)


def _set(n_scenes: int, per: int, value: float) -> SampleSet:
    m = n_scenes * per
    f = Features(np.full((m, 2, 3, 4), value, np.float32), np.ones((m, 2, 3), bool), np.zeros((m, 2, 5), np.float32),
                 np.ones((m, 2), bool), np.full((m, 5), value, np.float32))
    return SampleSet(f, np.full((m, 40, 4), value, np.float32), np.repeat(np.arange(n_scenes), per).astype(np.int32),
                     [f"s{value}-{i}" for i in range(n_scenes)], [0.1] * n_scenes)


def test_concat_keeps_every_scene_whole_and_distinct(tmp_path):
    demos, labelled = _set(6, 4, 1.0), _set(3, 5, 2.0)
    both = concat_samples(demos, labelled)
    assert len(both) == 24 + 15 and len(both.scene_ids) == 9
    assert (both.scene[24:] >= 6).all() and (both.target[24:] == 2.0).all()
    train, val = split_by_scene(both, 0.3, seed=0)
    assert not set(both.scene[train]) & set(both.scene[val])
    save_cache(tmp_path / "x.npz", both)
    back = load_cache(tmp_path / "x.npz")
    assert back.scene_ids == both.scene_ids and (back.scene == both.scene).all()


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from sncosim.dagger import main

    assert main([str(tmp_path / "missing.toml"), "--checkpoint", "models/ml_planner.pt", "--seeds", "1",
                 "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.toml" in err[0]
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "missing.toml"), "--checkpoint", "models/ml_planner.pt", "--seeds", "1,x",
              "--out", str(tmp_path / "x.npz")])
    assert e.value.code == 2 and not (tmp_path / "x.npz").exists()
