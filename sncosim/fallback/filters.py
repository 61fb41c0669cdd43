"""Stage 4 of the fallback layer: the cheap checks on every candidate, before any collision check.

Each candidate is checked for comfort (the config's feasibility preset) and physical
feasibility; legality only where it can matter, on the physically feasible candidates and the
emergency stops (the others count as failing every legality cause).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.fallback.candidates import EMERGENCY_STOP, Candidates
from sncosim.fallback.checks import any_failure
from sncosim.fallback.config import FallbackConfig
from sncosim.fallback.feasibility import feasibility_failures
from sncosim.fallback.legality import CAUSES as LEGALITY_CAUSES
from sncosim.fallback.legality import legality_failures
from sncosim.fallback.legality_map import LegalityMap
from sncosim.types import Observation


@dataclass(frozen=True)
class CandidateScreen:
    """The cheap checks' verdicts on N candidates, each (N,)."""

    comfort_ok: np.ndarray  # bool: within the comfort (feasibility) preset
    physical_ok: np.ndarray  # bool: within the physical preset
    legal_ok: np.ndarray  # bool: no legality cause fails (False where legality was not checked)
    failure_count: np.ndarray  # int: physical-feasibility plus legality causes failed


def screen_candidates(candidates: Candidates, dt: float, observation: Observation, config: FallbackConfig,
                      legality_map: LegalityMap | None, stopped_at: frozenset[str] = frozenset()) -> CandidateScreen:
    """Comfort, physical feasibility and legality of every candidate (see the module docstring)."""
    states = candidates.states
    count = len(states)
    if config.uses("feasibility"):
        comfort_failures = feasibility_failures(states, dt, observation.ego, config.feasibility)
        physical_failures = feasibility_failures(states, dt, observation.ego, config.physical)
    else:
        comfort_failures = physical_failures = {}
    physical_ok = ~any_failure(physical_failures, count)
    checked = np.flatnonzero(physical_ok | (candidates.family == EMERGENCY_STOP))
    legality_masks = {cause: np.ones(count, bool) for cause in LEGALITY_CAUSES}
    if config.uses("legality"):
        found = legality_failures(states[checked], dt, observation, legality_map, config.legality, stopped_at)
    else:
        found = {cause: np.zeros(len(checked), bool) for cause in LEGALITY_CAUSES}
    for cause, mask in found.items():
        legality_masks[cause][checked] = mask
    failure_count = sum(mask.astype(int) for mask in (*physical_failures.values(), *legality_masks.values()))
    return CandidateScreen(
        comfort_ok=~any_failure(comfort_failures, count),
        physical_ok=physical_ok,
        legal_ok=~any_failure(legality_masks, count),
        failure_count=np.asarray(failure_count),
    )
