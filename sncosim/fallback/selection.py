"""Stage 5 of the fallback layer: the paper's eq. 6, the feasible candidate closest to the proposal.

Distance is L2 over x, y of all states (the common prefix when lengths differ). Candidates that
pass the cheap checks (filters.py) are walked in order of distance and collision-checked lazily
(FIRST_COLLISION_CHUNK, then ``chunk_size`` at a time) until one is collision-free: the result equals
the full argmin, only the collision checks of farther candidates are skipped. Comfort-feasible
candidates are tried first, then physically feasible ones. Within a tier, when every candidate fails
a collision-likelihood cause, the closest whose boxes stay clear and that keeps the RSS safe distance
(only the close-call metrics TTC and headway fail) is taken before the next tier: a comfortable stop whose
TTC dips below 1.5 s while it brakes beats a jerk-limited maximum-braking stop that avoids the dip
(that is what made the layer emergency-brake at 2.5 m/s with 4 m to a queue). Emergency stops
are kept for real emergencies: every candidate would collide, break a rule or exceed the physical
limits, or no comfortable one is safe.

Gentle first (s22, the issue's hole 5): within a tier, candidates whose planned jerk never falls below
-GENTLE_JERK (m/s³) are walked before the others, each group closest first. The tracker turns a
planned braking onset into about 1.5x the jerk when executed (candidates.COMFORT_STOP_JERK), so a
comfort-feasible candidate braking in at 4 m/s³ (nuPlan's bound 4.13) was executed as discomfort
braking (< -5 m/s³) where a smoother one also passed every check (a one-step switch to
distance_keeping in a development scene: -7.6 m/s³ executed).

Kerb buffer (s20): within a tier, a collision-free candidate whose footprint comes within the kerb
buffer after being clear of it (``kerb_entries``, stage 2b's rule for the proposal) is taken only
when no collision-free candidate of the tier keeps out of it. Closest-first alone handed a
corner-cutting proposal's re-timed path (proposal_path) the wheel 1.5 cm inside the buffer; a step
later no candidate could get clear of the kerb (Monaco, idm+fallback: an emergency stop and a kerb
contact, where a lane-centre candidate 0.65 m from the kerb had passed every check).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sncosim.fallback.candidates import COMFORT_STOP_JERK
from sncosim.fallback.collision import LazyCollisionCheck
from sncosim.fallback.filters import CandidateScreen
from sncosim.types import JERK

COLLISION_CHUNK = 16  # candidates per collision-check batch while searching for the closest feasible one
# the first batch is smaller: the closest candidate is usually collision-free, and a collision check
# costs about 0.3 ms + 0.035 ms per candidate (bench/fallback.py's scenes), so 4 then 16 at a time
FIRST_COLLISION_CHUNK = 4
GENTLE_JERK = COMFORT_STOP_JERK  # m/s³: candidates that never brake in harder than this are tried first


def gentle(candidate_states: np.ndarray) -> np.ndarray:
    """(N,) True where a candidate's planned jerk (JERK column) stays >= -GENTLE_JERK at every state."""
    return np.fmin.reduce(candidate_states[:, :, JERK], axis=1, initial=np.inf) >= -GENTLE_JERK - 1e-6


def l2_distances(candidate_states: np.ndarray, proposal_states: np.ndarray) -> np.ndarray:
    """Squared L2 distance (N,) in m² over x, y of the common states of (N, T, 7) and (T', 7)."""
    common = min(len(proposal_states), candidate_states.shape[1])
    diff = candidate_states[:, :common, :2] - proposal_states[None, :common, :2]
    return (diff**2).sum(axis=(1, 2))


@dataclass(frozen=True)
class ClosestFeasibleSelector:
    """Eq. 6: the closest candidate that passes every check, comfort tier before physical tier (and in
    each, the gentle candidates before the others)."""

    chunk_size: int = COLLISION_CHUNK

    def select(self, proposal_states: np.ndarray, screen: CandidateScreen, collisions: LazyCollisionCheck,
               kerb_entries: Callable[[np.ndarray], np.ndarray] | None = None) -> int | None:
        """Index of the chosen candidate (of ``collisions.states``), or None when none passes.
        ``kerb_entries``: candidate indices (K,) -> (K,) bool, the candidate enters the kerb buffer."""
        distance = l2_distances(collisions.states, proposal_states)
        harsh = ~gentle(collisions.states)
        for feasible in (screen.comfort_ok, screen.physical_ok):
            order = np.flatnonzero(feasible & screen.legal_ok)
            order = order[np.lexsort((distance[order], harsh[order]))]  # gentle ones first, each closest first
            start = 0
            entering = None  # the closest collision-free candidate that enters the kerb buffer
            while start < len(order):
                size = min(FIRST_COLLISION_CHUNK, self.chunk_size) if start == 0 else self.chunk_size
                chunk, start = order[start : start + size], start + size
                collisions.check(chunk)
                collision_free = chunk[~collisions.collides[chunk]]
                if not len(collision_free):
                    continue
                if kerb_entries is None:
                    return int(collision_free[0])
                clean = collision_free[~kerb_entries(collision_free)]
                if len(clean):
                    return int(clean[0])
                if entering is None:
                    entering = int(collision_free[0])
            if entering is not None:
                return entering
            # every candidate of this tier was collision-checked above: the closest that is safe
            # (boxes clear, RSS distance kept) though a close call (TTC or headway) beats a harder tier
            safe = order[~collisions.unsafe[order]]
            if len(safe):
                return int(safe[0])
        return None
