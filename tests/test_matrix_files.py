"""The shipped fallback matrices: the evaluation seeds are disjoint from the development seeds, and
the ablation matrix switches off every check and candidate family once, on evaluation scenes."""

from __future__ import annotations

from pathlib import Path

from sncosim.fallback.config import ABLATIONS
from sncosim.runner.spec import load_matrix

MATRICES = Path(__file__).resolve().parent.parent / "scenarios" / "matrices"


def test_evaluation_seeds_are_not_development_seeds():
    dev = load_matrix(MATRICES / "fallback_dev.matrix.toml")
    ev = load_matrix(MATRICES / "fallback_eval.matrix.toml")
    assert len(ev.seeds) * 12 >= 600 and not set(dev.seeds) & set(ev.seeds)
    fresh = load_matrix(MATRICES / "fallback_fresh.matrix.toml")  # the second set (s24): disjoint from both
    assert fresh.scenarios == ev.scenarios and not set(fresh.seeds) & (set(dev.seeds) | set(ev.seeds))


def test_ablation_matrix_switches_off_every_family_once_on_evaluation_scenes():
    ab = load_matrix(MATRICES / "fallback_ablation.matrix.toml")
    ev = load_matrix(MATRICES / "fallback_eval.matrix.toml")
    assert set(ab.seeds) <= set(ev.seeds) and ab.scenarios == ev.scenarios
    off = [p.split("[no-")[1].rstrip("]") for p in ab.planners if "[no-" in p]
    assert sorted(off) == sorted(ABLATIONS)
    assert {"ml", "ml+fallback"} <= set(ab.planners)


def test_ml_test_seeds_were_never_used_to_train_validate_or_develop():
    """The ML planner's test set (issue 11): seeds disjoint from the DAgger rounds' (1-6), its
    development seeds (201-210), the validation seeds (401-402) and the fallback's sets."""
    test = load_matrix(MATRICES / "ml_test.matrix.toml")
    used = set(range(1, 7)) | set(range(201, 211)) | {401, 402}
    for name in ("fallback_dev", "fallback_eval", "fallback_fresh"):
        used |= set(load_matrix(MATRICES / f"{name}.matrix.toml").seeds)
    assert len(test.seeds) * 12 >= 360 and not set(test.seeds) & used
    assert {"ml", "expert"} <= set(test.planners)
