"""Stage 6 of the fallback layer: the least-harmful stop when no candidate passes every check.

Harm, in order: colliding earlier (the first colliding state of the forecast), breaking the RSS safe
distance, failing more physical-feasibility and legality checks. Among stops equal in all three and
colliding with nothing in the forecast, a comfortable stop (family ``comfort_stop``, jerk 3 m/s³,
the firmest first) goes before the jerk-limited maximum-braking one: when every candidate fails
only a path or dynamics check (the proposal's curvature rate in a turn, a footprint within 5 cm of
the kerb) and nothing is in the way, a maximum-braking stop avoids nothing and is itself a
discomfort-braking event (session 21: 42 of ml+fallback's 49 discomfort-braking scenes in the
held-out evaluation followed such a stop, 30 of them with no collision cause failed). With
something in the way, the stop that collides latest still wins; where every stop collides at the
same state while moving, the hardest braking does (it meets the collision slower); where it stands
when hit (a vehicle driving into it, s28), the comfortable one does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.fallback.candidates import COMFORT_STOP, EMERGENCY_STOP, Candidates
from sncosim.fallback.collision import MIN_SPEED, LazyCollisionCheck
from sncosim.fallback.filters import CandidateScreen
from sncosim.types import V


@dataclass(frozen=True)
class LeastHarmfulStop:
    """Of the stops (families ``family`` and ``gentle_family``), the one that collides latest, then
    keeps the RSS distance, then fails the fewest physical-feasibility and legality checks, then
    (colliding with nothing) is a comfortable stop, firmest first, rather than a maximum-braking one."""

    family: str = EMERGENCY_STOP
    gentle_family: str = COMFORT_STOP

    def choose(self, candidates: Candidates, screen: CandidateScreen, collisions: LazyCollisionCheck) -> int:
        """Index of the chosen stop among ``candidates`` (which hold at least one of ``family``)."""
        stops = np.flatnonzero((candidates.family == self.family) | (candidates.family == self.gentle_family))
        collisions.check(stops)
        hard = candidates.family[stops] == self.family
        first_hit = collisions.first_hit[stops]
        # the gentle stop where no stop collides, or where it stands when hit (s28: a vehicle driving into
        # the ego at rest counts); where the collision comes while moving, harder braking meets it slower
        steps = candidates.states.shape[1]
        at_rest = candidates.states[stops, np.minimum(first_hit, steps - 1), V] < MIN_SPEED
        gentle_last = np.where((first_hit >= steps) | at_rest, hard, ~hard)  # T: none
        firmness = candidates.states[stops, :, 4].min(axis=1)  # most negative acceleration (m/s²)
        order = np.lexsort((firmness, gentle_last, screen.failure_count[stops], collisions.unsafe[stops],
                            -first_hit))
        return int(stops[order[0]])
