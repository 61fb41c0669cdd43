"""Stage 4 of the fallback layer: the cheap checks on every candidate, before any collision check.

Each candidate is checked for comfort (the config's feasibility preset) and physical
feasibility; legality only where it can matter, on the physically feasible candidates and the
emergency stops (the others count as failing every legality cause).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.fallback.candidates import STOP_FAMILIES, Candidates, _lateral
from sncosim.fallback.checks import any_failure
from sncosim.fallback.config import FallbackConfig
from sncosim.fallback.feasibility import feasibility_failures_by_preset
from sncosim.fallback.legality import CAUSES as LEGALITY_CAUSES
from sncosim.fallback.legality import footprint_corners, footprint_state_masks, legality_failures
from sncosim.fallback.legality_map import LegalityMap
from sncosim.types import Observation


@dataclass(frozen=True)
class CandidateScreen:
    """The cheap checks' verdicts on N candidates, each (N,)."""

    comfort_ok: np.ndarray  # bool: within the comfort (feasibility) preset
    physical_ok: np.ndarray  # bool: within the physical preset
    legal_ok: np.ndarray  # bool: no legality cause fails (False where legality was not checked)
    failure_count: np.ndarray  # int: physical-feasibility plus legality causes failed
    # bool: right_of_way is the only legality cause that fails (with legal_ok, stage 6b's pool: decide.clearing_move)
    yield_only: np.ndarray | None = None


ARC_STEP_M = 0.1  # m between the arc-length samples of a candidate's footprint (footprint_states_by_arc)


def footprint_states_by_arc(candidates: Candidates, rows: np.ndarray, legality_map: LegalityMap,
                            vehicle) -> dict[str, np.ndarray] | None:
    """legality.footprint_state_masks of candidates ``rows`` (K, T), computed once per lateral profile on an
    arc-length grid of ARC_STEP_M instead of at every (candidate, state): a candidate's footprint depends
    on its arc length alone. A state between two samples takes the worse of both (a superset of the
    per-state answer off by at most ARC_STEP_M of travel). None when the candidates do not carry their arc."""
    grid = _arc_grid(candidates, rows)
    if grid is None:
        return None
    path, gather = grid
    return gather(footprint_state_masks(path, footprint_corners(path, vehicle), legality_map))


def _arc_grid(candidates: Candidates, rows: np.ndarray):
    """(poses (P, G, 3): x, y, heading of every lateral profile of ``rows`` on the arc-length grid, and a
    function from per-pose masks (P, G) to the rows' per-state masks (K, T)), or None without the arc."""
    if candidates.arc is None or candidates.ref is None or not len(rows):
        return None
    arc = candidates.arc[rows]
    lengths = candidates.lateral_length[rows]
    s0 = candidates.s0
    top = float(arc.max())
    grid = s0 + ARC_STEP_M * np.arange(int(np.ceil(max(top - s0, 0.0) / ARC_STEP_M)) + 2)
    pos = np.clip((arc - s0) / ARC_STEP_M, 0.0, len(grid) - 1)
    lo, hi = np.floor(pos).astype(int), np.ceil(pos).astype(int)
    profiles, which = np.unique(lengths, return_inverse=True)
    # every lateral profile in one pass over (P, G): one footprint lookup for all of them; the poses are
    # candidates.frenet_to_states' x, y, heading (the same floats), the reference line read once per grid point
    d, dp, _ = _lateral(*candidates.lateral_start, profiles[:, None], np.clip(grid - s0, 0.0, None)[None])
    xr, yr, thr, kr = candidates.ref.at(grid)
    path = np.stack([xr - np.sin(thr) * d, yr + np.cos(thr) * d, thr + np.arctan2(dp, 1.0 - kr * d)], axis=-1)
    which = which.reshape(-1, 1)
    return path, lambda masks: {cause: bad[which, lo] | bad[which, hi] for cause, bad in masks.items()}


def _legality_of(candidates: Candidates, rows: np.ndarray, dt: float, observation: Observation,
                 config: FallbackConfig, legality_map: LegalityMap | None, stopped_at: frozenset[str]):
    """Legality causes -> (len(rows),) masks, in one legality_failures call: rows on the reference line
    (finite lateral_length) with their footprints by arc length, the others (proposal_path) state by
    state; the footprints of both in one footprint lookup (each pose's verdict is its own)."""
    out = {cause: np.zeros(len(rows), bool) for cause in LEGALITY_CAUSES}
    if not len(rows):
        return out
    states = candidates.states[rows]
    per_state = None
    if legality_map is not None:
        on_ref = np.isfinite(candidates.lateral_length[rows])
        grid = _arc_grid(candidates, rows[on_ref]) if on_ref.any() else None
        if grid is None:
            on_ref = np.zeros(len(rows), bool)
        own = states[~on_ref][..., :3]  # x, y, heading at every state
        poses = [own.reshape(-1, 3)] if grid is None else [grid[0].reshape(-1, 3), own.reshape(-1, 3)]
        poses = np.concatenate(poses)
        flat = footprint_state_masks(poses, footprint_corners(poses, observation.vehicle), legality_map)
        n_grid = 0 if grid is None else grid[0].shape[0] * grid[0].shape[1]
        per_state = {cause: np.zeros(states.shape[:2], bool) for cause in flat}
        if grid is not None:
            for cause, bad in grid[1]({c: m[:n_grid].reshape(grid[0].shape[:2]) for c, m in flat.items()}).items():
                per_state[cause][on_ref] = bad
        for cause, bad in flat.items():
            per_state[cause][~on_ref] = bad[n_grid:].reshape(own.shape[:2])
    out.update(legality_failures(states, dt, observation, legality_map, config.legality, stopped_at,
                                 footprint_states=per_state))
    return out


def screen_candidates(candidates: Candidates, dt: float, observation: Observation, config: FallbackConfig,
                      legality_map: LegalityMap | None, stopped_at: frozenset[str] = frozenset()) -> CandidateScreen:
    """Comfort, physical feasibility and legality of every candidate (see the module docstring)."""
    states = candidates.states
    count = len(states)
    if config.uses("feasibility"):
        comfort_failures, physical_failures = feasibility_failures_by_preset(
            states, dt, observation.ego, (config.feasibility, config.physical))
    else:
        comfort_failures = physical_failures = {}
    physical_ok = ~any_failure(physical_failures, count)
    # the stops are legality-checked even when physically infeasible: stage 6 (emergency.py) compares
    # them by the checks they fail
    checked = np.flatnonzero(physical_ok | np.isin(candidates.family, STOP_FAMILIES))
    legality_masks = {cause: np.ones(count, bool) for cause in LEGALITY_CAUSES}
    if config.uses("legality"):
        found = _legality_of(candidates, checked, dt, observation, config, legality_map, stopped_at)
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
        yield_only=yield_only(legality_masks, count),
    )


def yield_only(legality_masks: dict[str, np.ndarray], count: int) -> np.ndarray:
    """(count,) True where right_of_way is the one legality cause that fails (masks by cause, as
    legality_failures gives them; a missing cause passes)."""
    others = {cause: mask for cause, mask in legality_masks.items() if cause != "right_of_way"}
    return legality_masks.get("right_of_way", np.zeros(count, bool)) & ~any_failure(others, count)
