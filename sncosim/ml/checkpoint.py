"""Checkpoints of the ML planner: weights + the FeatureConfig / ModelConfig they were trained with.

A checkpoint is a ``torch.save`` dict (loaded with ``weights_only=True``, so no code runs on load)::

    format          "sncosim-ml-checkpoint"
    version         1
    feature_config  FeatureConfig fields
    model_config    ModelConfig fields
    model           state_dict
    train_state     optional: optimizer state, step, epoch, RNG states (for resume)
    meta            optional: free-form numbers / strings (data hours, seed, timings)

Every user-facing failure (missing, corrupt, foreign or mismatched file) raises
:class:`CheckpointError`, a ``ValueError`` with a one-line message naming the file.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import fields
from pathlib import Path

import torch

from sncosim.files import atomic_write
from sncosim.ml.features import EGO_DIM_LEGACY, FeatureConfig
from sncosim.ml.model import ModelConfig, SafetyNetModel

FORMAT = "sncosim-ml-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file cannot be used (one-line message naming the file)."""


def save_checkpoint(
    path: str | os.PathLike,
    model: SafetyNetModel,
    feature_cfg: FeatureConfig,
    train_state: dict | None = None,
    meta: dict | None = None,
) -> None:
    """Write atomically (temp file + rename), so an interrupted save never leaves a torn file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": FORMAT,
        "version": VERSION,
        "feature_config": feature_cfg.to_dict(),
        "model_config": model.cfg.to_dict(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "train_state": train_state,
        "meta": meta or {},
    }
    atomic_write(path, lambda tmp: torch.save(blob, tmp))


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The raw checkpoint dict, validated (raises CheckpointError)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickle protocols: the error below says it all
            warnings.simplefilter("ignore")
            blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a corrupt file
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        reason = f"{type(exc).__name__}: {reason}" if reason != type(exc).__name__ else reason
        if "Weights only load failed" in reason:
            reason = "it holds Python objects other than weights; refused without running them (weights_only)"
        raise CheckpointError(f"{path}: not a readable checkpoint ({reason[:120]})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an sncosim ML checkpoint")
    if blob.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {blob.get('version')!r}, this sncosim reads {VERSION}")
    for key in ("feature_config", "model_config", "model"):
        if not isinstance(blob.get(key), dict):
            raise CheckpointError(f"{path}: checkpoint lacks '{key}'")
    return blob


def _config(cls, data: dict, path: Path, what: str):
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise CheckpointError(f"{path}: {what} has unknown keys {unknown} (written by another sncosim version?)")
    try:
        return cls(**data)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: bad {what}: {exc}") from None


def _legacy(data: dict, key: str, value) -> dict:
    """Checkpoints written before ``key`` existed were trained with ``value``."""
    return data if key in data else {**data, key: value}


def _legacy_features(data: dict) -> dict:
    """A stored feature config with the values of the keys added since (older checkpoints)."""
    return _legacy(_legacy(_legacy(data, "lane_relative", False), "route_polylines", 1), "leader_inputs", False)


def _diff(a: dict, b: dict) -> list[str]:
    return [f"{k}={a.get(k)!r} (checkpoint {b.get(k)!r})" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def load_model(path: str | os.PathLike) -> tuple[SafetyNetModel, FeatureConfig, dict]:
    """Build the model a checkpoint describes and load its weights (eval mode, CPU)."""
    path = Path(path)
    blob = read_checkpoint(path)
    fcfg = _config(FeatureConfig, _legacy_features(blob["feature_config"]), path, "feature config")
    mcfg = _config(ModelConfig, _legacy(blob["model_config"], "ego_dim", EGO_DIM_LEGACY), path, "model config")
    model = SafetyNetModel(mcfg)
    _load_state(model, blob, path)
    model.eval()
    return model, fcfg, blob.get("meta") or {}


def load_into(path: str | os.PathLike, model: SafetyNetModel, feature_cfg: FeatureConfig) -> dict:
    """Load weights into an existing model; refuse when the configs differ. Returns the blob."""
    path = Path(path)
    blob = read_checkpoint(path)
    d = _diff(feature_cfg.to_dict(), _legacy_features(blob["feature_config"]))
    if d:
        raise CheckpointError(f"{path}: feature config differs from this model's: {', '.join(d)}")
    d = _diff(model.cfg.to_dict(), _legacy(blob["model_config"], "ego_dim", EGO_DIM_LEGACY))
    if d:
        raise CheckpointError(f"{path}: model config differs from this model's: {', '.join(d)}")
    _load_state(model, blob, path)
    return blob


def _load_state(model: SafetyNetModel, blob: dict, path: Path) -> None:
    """Load the weights: a tensor with NaN or inf (a diverged training) is refused."""
    for name, value in blob["model"].items():
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{path}: weight {name!r} is not a tensor")
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise CheckpointError(f"{path}: weight {name!r} holds NaN or inf (a diverged training?)")
    try:
        model.load_state_dict(blob["model"], strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise CheckpointError(f"{path}: weights do not fit the model ({first[:160]})") from None


def init_from(path: str | os.PathLike, model: SafetyNetModel) -> list[str]:
    """Warm start: copy the weights of the checkpoint at ``path`` into ``model`` wherever the shapes
    agree; an input layer that gained input columns (the ego embedding of a checkpoint without
    lane-relative inputs) gets the old columns and zeros for the new ones, so the model starts out
    computing what the old one did. Returns the names of the weights left as initialised."""
    path = Path(path)
    blob = read_checkpoint(path)
    own = model.state_dict()
    left = []
    with torch.no_grad():
        for name, value in own.items():
            old = blob["model"].get(name)
            if not isinstance(old, torch.Tensor):
                left.append(name)
            elif old.shape == value.shape:
                value.copy_(old)
            elif old.dim() == 2 and old.shape[0] == value.shape[0] and old.shape[1] < value.shape[1]:
                value.zero_()
                value[:, : old.shape[1]] = old
            else:
                left.append(name)
    return left
