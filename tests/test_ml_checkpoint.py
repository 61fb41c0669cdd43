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
