"""Checkpoints: round trip, refusing mismatched configs, one clear line for a bad file."""

from dataclasses import replace

import pytest
import torch

from sncosim.ml.checkpoint import CheckpointError, load_into, load_model, save_checkpoint
from sncosim.ml.features import FEATURE_FIELDS
from sncosim.ml.model import SafetyNetModel
from tests.test_ml_helpers import TINY_FEATURES, TINY_MODEL
from tests.test_ml_model import _batch

torch.set_num_threads(1)


def test_round_trip_identical_predictions(tmp_path):
    torch.manual_seed(3)
    m = SafetyNetModel(TINY_MODEL).eval()
    p = tmp_path / "m.pt"
    save_checkpoint(p, m, TINY_FEATURES, meta={"seed": 3})
    m2, fcfg, meta = load_model(p)
    assert fcfg == TINY_FEATURES and m2.cfg == TINY_MODEL and meta["seed"] == 3
    b = _batch()
    a = m(*(b[k] for k in FEATURE_FIELDS))
    c = m2(*(b[k] for k in FEATURE_FIELDS))
    assert torch.equal(a.states, c.states) and torch.equal(a.jerk, c.jerk)


def test_mismatched_configs_are_refused(tmp_path):
    m = SafetyNetModel(TINY_MODEL)
    p = tmp_path / "m.pt"
    save_checkpoint(p, m, TINY_FEATURES)
    with pytest.raises(CheckpointError, match="feature config differs.*max_agents"):
        load_into(p, SafetyNetModel(TINY_MODEL), replace(TINY_FEATURES, max_agents=7))
    with pytest.raises(CheckpointError, match="model config differs.*d_model"):
        load_into(p, SafetyNetModel(replace(TINY_MODEL, d_model=64)), TINY_FEATURES)


@pytest.mark.parametrize("content", [b"", b"garbage not a checkpoint", b"PK\x03\x04broken zip"])
def test_corrupt_file_gives_one_line_naming_it(tmp_path, content):
    p = tmp_path / "bad.pt"
    p.write_bytes(content)
    with pytest.raises(CheckpointError) as e:
        load_model(p)
    msg = str(e.value)
    assert str(p) in msg and "\n" not in msg
    assert isinstance(e.value, ValueError)


def test_missing_and_foreign_files(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_model(tmp_path / "nope.pt")
    p = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, p)
    with pytest.raises(CheckpointError, match="not an sncosim ML checkpoint"):
        load_model(p)


def test_truncated_checkpoint(tmp_path):
    m = SafetyNetModel(TINY_MODEL)
    p = tmp_path / "m.pt"
    save_checkpoint(p, m, TINY_FEATURES)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=str(p).replace("\\", "\\\\")):
        load_model(p)


def _legacy_file(tmp_path):
    """A checkpoint as written before the lane-relative inputs (no lane_relative / ego_dim keys)."""
    torch.manual_seed(5)
    m = SafetyNetModel(replace(TINY_MODEL, ego_dim=3)).eval()
    p = tmp_path / "legacy.pt"
    save_checkpoint(p, m, replace(TINY_FEATURES, lane_relative=False, leader_inputs=False, route_polylines=1))
    blob = torch.load(p, weights_only=True)
    del blob["feature_config"]["lane_relative"], blob["model_config"]["ego_dim"]
    del blob["feature_config"]["route_polylines"], blob["feature_config"]["leader_inputs"]
    torch.save(blob, p)
    return p, m


def test_checkpoint_without_lane_relative_keys_loads_as_legacy(tmp_path):
    p, m = _legacy_file(tmp_path)
    m2, fcfg, _ = load_model(p)
    assert fcfg.lane_relative is False and fcfg.ego_dim == 3 and m2.cfg.ego_dim == 3
    assert fcfg.route_polylines == 1  # one coarse route polyline, as before route_polylines existed
    b = _batch()
    b["ego"] = b["ego"][:, :3]
    assert torch.equal(m(*(b[k] for k in FEATURE_FIELDS)).states, m2(*(b[k] for k in FEATURE_FIELDS)).states)


def test_warm_start_from_a_legacy_checkpoint_predicts_what_it_did(tmp_path):
    """init_from: the new ego-embedding columns start at zero, so at offset 0 / heading error 0 the
    warm-started model equals the old one, and it does see the new inputs once they are non-zero."""
    from sncosim.ml.checkpoint import init_from

    p, old = _legacy_file(tmp_path)
    new = SafetyNetModel(TINY_MODEL).eval()
    assert init_from(p, new) == []
    b = _batch()
    b["ego"][:, 3:] = 0.0
    b3 = {**b, "ego": b["ego"][:, :3]}
    before = old(*(b3[k] for k in FEATURE_FIELDS)).states
    torch.testing.assert_close(new(*(b[k] for k in FEATURE_FIELDS)).states, before)
    with torch.no_grad():
        new.ego_embed[0].weight[:, 3:] += 0.1
    b["ego"][:, 3] = 1.0
    assert not torch.allclose(new(*(b[k] for k in FEATURE_FIELDS)).states, before)


def test_checkpoint_without_steering_rate_limits_decodes_without_the_clip(tmp_path):
    """Checkpoints written before the decoder's steering-rate clip keep their decoder: the planner
    takes the clip from the checkpoint, the other limits from the vehicle."""
    from sncosim.planners.ml import MLPlanner
    from sncosim.types import VehicleParams

    torch.manual_seed(6)
    p = tmp_path / "old_limits.pt"
    save_checkpoint(p, SafetyNetModel(TINY_MODEL), TINY_FEATURES)
    new = MLPlanner(p).limits
    assert new.clips_curvature_rate and new.max_curvature_rate == TINY_MODEL.kinematic_limits.max_curvature_rate
    blob = torch.load(p, weights_only=True)
    del blob["model_config"]["limits"]["max_curvature_rate"], blob["model_config"]["limits"]["max_steering_jerk"]
    torch.save(blob, p)
    m, _, _ = load_model(p)
    assert not m.limits.clips_curvature_rate
    old = MLPlanner(p).limits
    assert not old.clips_curvature_rate and old.max_curvature == VehicleParams().max_curvature
