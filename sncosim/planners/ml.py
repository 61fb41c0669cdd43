"""The ML planner (SafetyNet's learned component) behind the Planner protocol.

Each step: ``extract_features`` on the live Observation (the same function training used) →
the network's jerk / curvature for T = 40 steps → the numpy kinematic rollout
(:func:`sncosim.kinematics.rollout`, the model the network's decoder mirrors) from the ego's
current state in the world frame, clipped by the ego's own limits.

The network runs as :class:`sncosim.ml.model.FastControls` (float32 numpy from the checkpoint's
weights, ~2.5x cheaper than the torch call at batch size 1; equal to it within float32 rounding,
``tests/test_ml_fast.py``). ``MLPlanner(..., fast=False)`` runs the torch model instead.
"""

from __future__ import annotations

import functools
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from sncosim.kinematics import KinematicLimits, rollout
from sncosim.ml.checkpoint import load_model
from sncosim.ml.features import FEATURE_FIELDS, extract_features
from sncosim.ml.model import FastControls, SafetyNetModel
from sncosim.planners.base import PLAN_DT_S, PlannerInit, PlannerOutput
from sncosim.types import Observation, VehicleParams

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent.parent / "models" / "ml_planner.pt"
MODEL_CACHE_SIZE = 4  # checkpoints kept loaded per process (a dataset-size study has a few)
# BLAS threads for the numpy network: its products are small, and a second OpenBLAS thread on a
# busy core stalls a plan for milliseconds (bench/ml_plan.py, 2 busy cores: p95 17 ms with the
# default 2 threads, 5 ms with 1); a worker process runs one cell per core anyway
BLAS_THREADS = 1


@functools.lru_cache(maxsize=MODEL_CACHE_SIZE)
def _cached_model(path: str, mtime_ns: int, size: int):
    """load_model once per process and checkpoint file version: a worker runs many cells, and the
    model is only read (eval mode, inference_mode), so every planner of the process can share it."""
    return load_model(path)


@functools.lru_cache(maxsize=MODEL_CACHE_SIZE)
def _fast_controls(model: SafetyNetModel) -> FastControls:
    """The numpy inference path of a (cached, read-only) model, built once per model; limits the
    process's BLAS to BLAS_THREADS (a process-wide setting, kept)."""
    threadpool_limits(limits=BLAS_THREADS, user_api="blas")
    return FastControls.from_model(model)


def shared_model(path: Path):
    """(model, feature config, meta) of the checkpoint at ``path``, loaded once per process
    (reloaded when the file changes; a missing file raises CheckpointError as load_model does)."""
    try:
        st = os.stat(path)
    except OSError:
        return load_model(path)  # the checkpoint module's own one-line error
    return _cached_model(str(path), st.st_mtime_ns, st.st_size)


class MLPlanner:
    """``MLPlanner(checkpoint_path=None, fast=True)``: the shipped model in ``models/`` unless a path
    is given; ``fast=False`` runs the network in torch (the reference the fast path is tested against).

    Raises :class:`sncosim.ml.checkpoint.CheckpointError` (a ValueError, one line naming the file)
    when the checkpoint is missing, corrupt or does not fit.
    """

    name = "ml"

    def __init__(self, checkpoint_path: str | Path | None = None, fast: bool = True) -> None:
        self.checkpoint_path = Path(checkpoint_path) if checkpoint_path else DEFAULT_CHECKPOINT
        self.model, self.feature_cfg, self.meta = shared_model(self.checkpoint_path)
        self.fast = _fast_controls(self.model) if fast else None
        self.limits = self._decoder_limits(VehicleParams())
        self.dt = self.model.cfg.dt

    def _decoder_limits(self, vehicle: VehicleParams) -> KinematicLimits:
        """The vehicle's limits with the steering-rate clip the model was trained through (none for
        checkpoints written before it)."""
        trained = self.model.cfg.kinematic_limits
        return replace(KinematicLimits.from_vehicle(vehicle), max_curvature_rate=trained.max_curvature_rate,
                       max_steering_jerk=trained.max_steering_jerk)

    def initialize(self, init: PlannerInit) -> None:
        self.limits = self._decoder_limits(init.vehicle)
        if abs(self.model.cfg.dt - PLAN_DT_S) > 1e-9:  # pragma: no cover - a checkpoint for another rate
            raise ValueError(f"{self.checkpoint_path}: model step {self.model.cfg.dt} s, planner step {PLAN_DT_S} s")

    def controls(self, observation: Observation) -> tuple[np.ndarray, np.ndarray]:
        """The network's raw jerk (T,) and curvature (T,) for one observation (float64)."""
        f = extract_features(observation, self.feature_cfg)
        if self.fast is not None:
            jerk, kappa = self.fast(f.points, f.point_mask, f.attrs, f.poly_mask, f.ego)
            return jerk.astype(float), kappa.astype(float)
        with torch.inference_mode():
            args = [torch.from_numpy(np.ascontiguousarray(getattr(f, n)))[None] for n in FEATURE_FIELDS]
            jerk, kappa = self.model.controls(*args)
        return jerk[0].numpy().astype(float), kappa[0].numpy().astype(float)

    def plan(self, observation: Observation) -> PlannerOutput:
        jerk, kappa = self.controls(observation)
        return PlannerOutput(trajectory=rollout(observation.ego, jerk, kappa, self.dt, self.limits))
