"""Every check of the fallback layer on a batch of trajectories: feasibility, legality, collision.

``failed_checks`` is what stage 2 of ``decide`` runs on the proposal: cause name -> (N,) mask of
failures, for every cause in ALL_CAUSES (the order reports use).
"""

from __future__ import annotations

import numpy as np

from sncosim.fallback.collision import CAUSES as COLLISION_CAUSES
from sncosim.fallback.collision import collision_failures
from sncosim.fallback.config import FallbackConfig
from sncosim.fallback.feasibility import CAUSES as FEASIBILITY_CAUSES
from sncosim.fallback.feasibility import feasibility_failures
from sncosim.fallback.legality import CAUSES as LEGALITY_CAUSES
from sncosim.fallback.legality import legality_failures
from sncosim.fallback.legality_map import LegalityMap
from sncosim.fallback.limits import FeasibilityLimits
from sncosim.fallback.prediction import AgentForecast
from sncosim.types import Observation

ALL_CAUSES = FEASIBILITY_CAUSES + LEGALITY_CAUSES + COLLISION_CAUSES


def failed_checks(
    states: np.ndarray,
    dt: float,
    observation: Observation,
    forecast: AgentForecast,
    config: FallbackConfig,
    legality_map: LegalityMap | None,
    *,
    limits: FeasibilityLimits | None = None,
    stopped_at: frozenset[str] = frozenset(),
) -> dict[str, np.ndarray]:
    """Every check on ``states`` (N, T, 7) at ``dt`` (s): cause -> (N,) failure mask.

    ``limits`` defaults to the config's feasibility preset (COMFORT); ``stopped_at`` are the
    from-lanes of stop links where the ego already made its full stop. A family switched off in
    ``config.off`` reports no failures, except ``non_finite``: a NaN/inf trajectory is never executable.
    A non-finite trajectory has no geometry, so legality and collision run on the finite ones only."""
    states = np.asarray(states)
    count = len(states)
    out = {cause: np.zeros(count, bool) for cause in ALL_CAUSES}
    if config.uses("feasibility"):
        out.update(feasibility_failures(states, dt, observation.ego, limits or config.feasibility))
    finite = np.isfinite(states).all(axis=(1, 2))
    out["non_finite"] = ~finite
    if not finite.any():
        return out
    sub = states if finite.all() else states[finite]
    rest: dict[str, np.ndarray] = {}
    if config.uses("legality"):
        rest.update(legality_failures(sub, dt, observation, legality_map, config.legality, stopped_at))
    if config.uses("collision"):
        rest.update(collision_failures(sub, observation.vehicle, forecast, config.collision)[0])
    for cause, mask in rest.items():
        out[cause][finite] = mask
    return out


def any_failure(masks: dict[str, np.ndarray], count: int) -> np.ndarray:
    """(count,) True where any of the (count,) ``masks`` is."""
    failing = np.zeros(count, bool)
    for mask in masks.values():
        failing |= mask
    return failing
