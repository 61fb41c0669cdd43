"""Training to a validation plateau (TrainConfig.patience) on a tiny synthetic sample set."""

import numpy as np

from sncosim.ml.checkpoint import read_checkpoint
from sncosim.ml.dataset import SampleSet
from sncosim.ml.features import Features, extract_features
from sncosim.ml.train import TrainConfig, train
from tests.test_ml_helpers import TINY_FEATURES, TINY_MODEL, make_obs


def _samples(n_scenes: int = 4, per_scene: int = 8) -> SampleSet:
    """Straight-road observations at different speeds; target: constant speed along +x."""
    feats, targets, scene = [], [], []
    T = TINY_MODEL.horizon
    t = np.arange(1, T + 1) * TINY_MODEL.dt
    for s in range(n_scenes):
        for i in range(per_scene):
            v = 3.0 + s + 0.5 * i
            feats.append(extract_features(make_obs(v=v), TINY_FEATURES))
            targets.append(np.stack([v * t, 0 * t, 0 * t, 0 * t + v], -1).astype(np.float32))
            scene.append(s)
    return SampleSet(Features.stack(feats), np.stack(targets), np.array(scene), [f"s{k}" for k in range(n_scenes)],
                     [0.1] * n_scenes)


def test_training_stops_at_the_validation_plateau_and_keeps_the_best_epoch(tmp_path):
    ss = _samples()
    logs: list[str] = []
    # a drop of 99 % per epoch is never reached: every epoch after the first is stale
    tcfg = TrainConfig(epochs=20, batch_size=8, lr=1e-3, perturb_prob=0.0, patience=2, plateau_min_drop=0.99,
                       plateau_lr_drops=0, device="cpu")
    idx = np.arange(len(ss))
    m = train(ss, tmp_path / "m.pt", TINY_FEATURES, TINY_MODEL, tcfg, train_idx=idx[ss.scene < 3],
              val_idx=idx[ss.scene == 3], log=logs.append, progress=False)
    assert m["epochs_run"] == 3  # epoch 1 sets the mark, epochs 2 and 3 do not beat it by 99 %
    assert any("validation plateau" in s for s in logs)
    saved = read_checkpoint(tmp_path / "m.pt")["meta"]
    assert saved["epoch"] == m["epoch"] <= 3 and saved["val_ade_4s"] == round(m["val_ade_4s"], 4)


def test_without_patience_every_epoch_runs(tmp_path):
    ss = _samples(n_scenes=2, per_scene=4)
    idx = np.arange(len(ss))
    tcfg = TrainConfig(epochs=3, batch_size=8, perturb_prob=0.0, device="cpu")
    m = train(ss, tmp_path / "m.pt", TINY_FEATURES, TINY_MODEL, tcfg, train_idx=idx[ss.scene == 0],
              val_idx=idx[ss.scene == 1], log=lambda s: None, progress=False)
    assert m["epoch"] == 3 and "epochs_run" not in m


def test_study_reports_the_ade_of_networks_not_in_training(tmp_path):
    """--val-data: the plateau is found on held-out training scenes, the ADE reported is the other set's."""
    from sncosim.ml.evaluate import dataset_size_study, eval_checkpoint

    train_set = _samples(n_scenes=4, per_scene=4)
    other = _samples(n_scenes=2, per_scene=4)  # stands in for demonstrations of unseen networks
    other = SampleSet(other.features, other.target * 1.5, other.scene, ["v0", "v1"], other.scene_hours)
    tcfg = TrainConfig(epochs=2, batch_size=8, perturb_prob=0.0, patience=1, device="cpu", val_fraction=0.25)
    rows = dataset_size_study(train_set, tmp_path, TINY_FEATURES, TINY_MODEL, tcfg, [0.1, 0.3], log=lambda s: None,
                              val=other)
    assert [r["val_samples"] for r in rows] == [len(other)] * 2
    for r, h in zip(rows, (0.1, 0.3)):
        on_other = eval_checkpoint(tmp_path / f"study-{h:g}h.pt", other, np.arange(len(other)))
        assert r["ade_4s"] == round(on_other["ade_4s"], 3) and "stop_ade_4s" in r
        assert r["ade_4s"] != r["stop_ade_4s"]  # targets 1.5x as far: not the held-out training scenes' figure


def test_each_plateau_cuts_the_learning_rate_until_the_cuts_are_spent(tmp_path):
    ss = _samples()
    logs: list[str] = []
    tcfg = TrainConfig(epochs=20, batch_size=8, lr=1e-3, perturb_prob=0.0, patience=2, plateau_min_drop=0.99,
                       plateau_lr_drops=2, plateau_lr_factor=0.1, device="cpu")
    idx = np.arange(len(ss))
    m = train(ss, tmp_path / "m.pt", TINY_FEATURES, TINY_MODEL, tcfg, train_idx=idx[ss.scene < 3],
              val_idx=idx[ss.scene == 3], log=logs.append, progress=False)
    # 1 + 2 stale epochs, a cut, 2 stale, a cut, 2 stale: stop
    assert m["epochs_run"] == 7
    assert [s.split(":")[0] for s in logs if "learning rate x" in s] == ["validation plateau 1", "validation plateau 2"]
    assert [s.split("-> ")[1] for s in logs if "learning rate x" in s] == ["1.00e-04", "1.00e-05"]
    assert any("after 2 learning-rate cuts" in s for s in logs)


def test_a_resumed_plateau_run_ends_where_the_uninterrupted_one_does(tmp_path):
    """--resume keeps the plateau search's state (best ADE, stale epochs, learning-rate cuts): without it a
    resumed run counted its first epoch as a new best and trained at the uncut learning rate."""
    ss = _samples()
    idx = np.arange(len(ss))
    split = {"train_idx": idx[ss.scene < 3], "val_idx": idx[ss.scene == 3]}
    common = dict(epochs=20, batch_size=8, lr=1e-3, perturb_prob=0.0, patience=2, plateau_min_drop=0.99,
                  plateau_lr_drops=2, plateau_lr_factor=0.1, device="cpu")
    whole_log: list[str] = []
    whole = train(ss, tmp_path / "whole.pt", TINY_FEATURES, TINY_MODEL, TrainConfig(**common), **split,
                  log=whole_log.append, progress=False)
    # 24 training samples, 3 steps an epoch: 12 steps stop the first part after epoch 4, past the first cut
    part_log: list[str] = []
    train(ss, tmp_path / "part.pt", TINY_FEATURES, TINY_MODEL, TrainConfig(**common, max_steps=12), **split,
          log=part_log.append, progress=False)
    assert any("validation plateau 1" in s for s in part_log)
    resumed = train(ss, tmp_path / "part.pt", TINY_FEATURES, TINY_MODEL, TrainConfig(**common), **split,
                    resume=True, log=part_log.append, progress=False)
    assert resumed["epochs_run"] == whole["epochs_run"] == 7
    assert resumed["epoch"] == whole["epoch"] and resumed["val_ade_4s"] == whole["val_ade_4s"]
    cuts = [s.split("-> ")[1] for s in whole_log if "learning rate x" in s]
    assert cuts == ["1.00e-04", "1.00e-05"]
    start = part_log.index(next(s for s in part_log if s.startswith("resumed")))
    resumed_cuts = [s.split("-> ")[1] for s in part_log[start:] if "learning rate x" in s]
    assert resumed_cuts and cuts[-len(resumed_cuts):] == resumed_cuts  # goes on from the saved epoch's cuts
    # a finished run resumed again replays the epochs after its best one and stops at the same plateau
    again = train(ss, tmp_path / "part.pt", TINY_FEATURES, TINY_MODEL, TrainConfig(**common), **split, resume=True,
                  log=lambda s: None, progress=False)
    assert (again["epochs_run"], again["epoch"], again["val_ade_4s"]) == (7, whole["epoch"], whole["val_ade_4s"])
