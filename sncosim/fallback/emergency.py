"""Stage 6 of the fallback layer: the least-harmful stop when no candidate passes every check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.fallback.candidates import EMERGENCY_STOP, Candidates
from sncosim.fallback.collision import LazyCollisionCheck
from sncosim.fallback.filters import CandidateScreen


@dataclass(frozen=True)
class LeastHarmfulStop:
    """Of the candidates of family ``family`` (the jerk-limited maximum-braking stops), the one
    that collides latest, then fails the fewest physical-feasibility and legality checks."""

    family: str = EMERGENCY_STOP

    def choose(self, candidates: Candidates, screen: CandidateScreen, collisions: LazyCollisionCheck) -> int:
        """Index of the chosen stop among ``candidates`` (which hold at least one of ``family``)."""
        stops = np.flatnonzero(candidates.family == self.family)
        collisions.check(stops)
        order = np.lexsort((screen.failure_count[stops], -collisions.first_hit[stops]))
        return int(stops[order[0]])
