"""The fallback layer's decision for one step (the paper's Sec. III-C, Fig. 1), in numbered stages.

1. predict the agents (the context's predictor);
2. check the proposal: dynamic feasibility (COMFORT), legality, collision likelihood; if it passes
   it runs unchanged ('feasible'), unless it comes within the kerb buffer (10-35 cm, widening with
   speed, more than the candidates must keep) and a comfort-tier candidate of stage 5 keeps clear of it;
3. generate candidates from the ego's state (candidates.py): Werling's in the route's Frenet frame,
   and the proposal's own path re-timed (unless the proposal's path is what failed);
4. cheap filters: comfort / physical feasibility and legality of every candidate (filters.py);
5. select (eq. 6): the feasible candidate closest in L2 to the proposal, collision-checked lazily
   (selection.py), labelled 'fallback'; within a tier the gentle candidates (never braking in
   harder than 3 m/s³) go first, and one that keeps out of the kerb buffer (as stage 2b asks of the
   proposal) before one that enters it;
6. emergency: when none is feasible, the least-harmful stop (emergency.py), labelled 'emergency': a
   comfortable stop where nothing is in the way, else the jerk-limited maximum-braking stop;
   6b: inside the junction, where even that stop is forecast to be hit, a move that clears the foe's
   path, legal or breaking only right of way, if one keeps clear (``clearing_move``: the RSS distance
   kept if it can be, else touching nothing);
7. confirm harsh braking: a choice that brakes in harder than the gentle bound (selection.GENTLE_JERK)
   right after a step that did not is replaced, for this one step, by the firmest comfortable stop
   when that stop is legal and its first predicted contact is at least CONFIRM_AFTER_S away (or
   none): the threat must still be there 0.1 s later. One-step threats (a forecast or a footprint
   that flickers for a single step) were half of ml+fallback's discomfort braking in the held-out
   evaluation (session 22: 5 of the first half's 10 scenes: feasible or a gentle candidate, one
   step of maximum braking, then feasible again).
"""

from __future__ import annotations

import numpy as np

from sncosim.fallback.candidates import (
    COMFORT_STOP,
    PROPOSAL_PATH,
    Candidates,
    generate_candidates,
    proposal_path_candidates,
    with_proposal_path,
)
from sncosim.fallback.checks import ALL_CAUSES, failed_checks
from sncosim.fallback.collision import LazyCollisionCheck
from sncosim.fallback.context import FallbackContext
from sncosim.fallback.filters import screen_candidates
from sncosim.fallback.legality import bumper_travel, footprint_corners, past_route_end
from sncosim.fallback.selection import COLLISION_CHUNK, gentle, l2_distances
from sncosim.types import A, Decision, Observation, Trajectory

# a proposal failing these has a bad path, not a bad speed: slowing down along it only stops short of
# the kerb or in the oncoming lane, so the proposal_path family is not generated
# Stage 2b's cause: the proposal passed every check but comes within the kerb buffer. Its own name, so
# the cause tables (Fig. 6) do not count it as an off_drivable failure, which it is not.
KERB_BUFFER = "kerb_buffer"
PATH_CAUSES = frozenset({"off_drivable", "wrong_way", KERB_BUFFER})
CONFIRM_AFTER_S = 2.0  # s: a threat predicted this far ahead or later can wait one step for confirmation


def decide(
    observation: Observation,
    proposal: Trajectory,
    context: FallbackContext,
    *,
    stopped_at: frozenset[str] = frozenset(),
    harsh_before: bool = True,
) -> Decision:
    """The layer's decision on ``proposal`` (see the module docstring). ``stopped_at``: from-lanes of
    stop links where the ego already made its full stop (remembered by the caller across steps);
    ``harsh_before``: the plan executed at the previous step braked in harder than the gentle bound
    (stage 7 confirms only a change to harsh braking; True, the default, switches stage 7 off)."""
    config, legality_map = context.config, context.legality_map
    steps = max(len(proposal) - 1, 1)
    dt = proposal.dt

    # 1 predict the agents
    forecast = context.predictor.predict(observation.agents, steps, dt)

    # 2 check the proposal
    proposal_failures = failed_checks(proposal.states[None], dt, observation, forecast, config, legality_map,
                                      stopped_at=stopped_at)
    failed = tuple(cause for cause in ALL_CAUSES if proposal_failures[cause][0])
    # 2b the kerb buffer: a preference, not a rule (only a comfortable candidate replaces the proposal)
    buffer_only = (not failed and config.uses("legality")
                   and enters_kerb_buffer(proposal.states, observation, legality_map))
    feasible = Decision(label="feasible", failed_checks=(), executed=proposal, proposal=proposal)
    if not failed and not buffer_only:
        return feasible
    failed = failed or (KERB_BUFFER,)

    # 3 generate candidates
    candidates = candidate_set(observation, proposal, config, path_ok=not set(failed) & PATH_CAUSES)

    # 4 cheap filters
    screen = screen_candidates(candidates, dt, observation, config, legality_map, stopped_at)
    collisions = LazyCollisionCheck(candidates.states, observation.vehicle, forecast, config.collision,
                                    enabled=config.uses("collision"))

    # 5 select (eq. 6); a non-finite proposal is measured by its finite states (or the ego's path)
    def kerb(rows: np.ndarray) -> np.ndarray:
        return entering_kerb_buffer(candidates.states[rows], observation, legality_map)

    reference = finite_reference(proposal, observation)
    chosen = context.selector.select(reference, screen, collisions,
                                     kerb_entries=kerb if config.uses("legality") else None)
    if buffer_only and (chosen is None or not screen.comfort_ok[chosen]):
        return feasible
    label = "fallback"
    if chosen is None:
        # 6 emergency
        label, chosen = "emergency", context.emergency.choose(candidates, screen, collisions)
        # 6b in the junction, every stop is run into: clear the foe's path
        if collisions.first_hit[chosen] < candidates.states.shape[1] and in_junction(observation):
            way_out = clearing_move(reference, screen, collisions)
            chosen = chosen if way_out is None else way_out

    # 7 confirm harsh braking
    waiting = False
    if not harsh_before and not gentle(candidates.states[chosen][None])[0]:
        wait = waiting_stop(candidates, screen, collisions, dt)
        if wait is not None:
            chosen, waiting = wait, True
    return Decision(label, failed, _executed(proposal, candidates.states[chosen]), proposal,
                    str(candidates.family[chosen]), confirming=waiting)


def clearing_move(reference: np.ndarray, screen, collisions: LazyCollisionCheck) -> int | None:
    """Stage 6b: when even the least-harmful stop is forecast to be hit (and the ego is inside the
    junction: ``in_junction``), the physically feasible candidate that is legal or fails right_of_way
    only, in two passes: first one whose boxes stay clear with the RSS distance kept (a close call by
    TTC or headway allowed), then one whose boxes touch nothing at all (the RSS distance to a leader
    broken: a close call, not a contact); within a pass comfort-feasible before physically feasible,
    gentle before harsh, then closest to the proposal (L2, eq. 6's distance), as stage 5 walks them;
    None when there is none. Yielding keeps the ego out of a foe's way; where the ego is in it already,
    a stop is where the foe hits it (s28, stress grid: stopped in a left turn across the lane of a
    red-light runner that had stopped and pulled away again), and clearing the foe's path is the only
    move that avoids the contact. The second pass (s29, stress intersection, dev seed 1): crossing
    behind a cyclist at 5 m/s, the ego could neither stop (an oncoming left-turner that did not yield
    was forecast into every stop) nor keep the RSS distance to the cyclist; it stopped and was hit."""
    if screen.yield_only is None:
        return None
    pool = np.flatnonzero(screen.physical_ok & (screen.legal_ok | screen.yield_only))
    if not len(pool):
        return None
    states = collisions.states[pool]
    pool = pool[np.lexsort((l2_distances(states, reference), ~gentle(states), ~screen.comfort_ok[pool]))]
    for start in range(0, len(pool), COLLISION_CHUNK):
        chunk = pool[start : start + COLLISION_CHUNK]
        collisions.check(chunk)
        clear = chunk[~collisions.unsafe[chunk]]
        if len(clear):
            return int(clear[0])
    untouched = pool[collisions.first_hit[pool] >= collisions.states.shape[1]]
    return int(untouched[0]) if len(untouched) else None


def in_junction(observation: Observation) -> bool:
    """The ego's lane is a junction-internal one (it is past its stop line, inside the junction)."""
    lane = next((lane for lane in observation.lanes if lane.id == observation.ego_lane_id), None)
    return lane is not None and lane.is_internal


def waiting_stop(candidates: Candidates, screen, collisions: LazyCollisionCheck, dt: float) -> int | None:
    """Stage 7: the firmest comfortable stop, if it is legal and collides with nothing predicted
    before CONFIRM_AFTER_S (s); else None (the harsh choice stands)."""
    stops = np.flatnonzero((candidates.family == COMFORT_STOP) & screen.legal_ok)
    if not len(stops):
        return None
    firmest = int(stops[np.argmin(candidates.states[stops, :, A].min(axis=1))])
    collisions.check(np.array([firmest]))
    if collisions.collides[firmest] and collisions.first_hit[firmest] * dt < CONFIRM_AFTER_S:
        return None
    return firmest


def enters_kerb_buffer(states: np.ndarray, observation: Observation, legality_map) -> bool:
    """Stage 2b: the proposal (T, 7) comes within the kerb buffer (legality_map.kerb_buffer_at the ego's speed) after
    being clear of it: the layer takes over while candidates still have room. A proposal that starts
    within the buffer (a tight turn on the lane centre) answers to off_drivable's 5 cm only."""
    if not np.isfinite(states).all():
        return False
    return bool(entering_kerb_buffer(states[None], observation, legality_map)[0])


def entering_kerb_buffer(states: np.ndarray, observation: Observation, legality_map) -> np.ndarray:
    """(N,) of plans (N, T, 7): the footprint comes within the kerb buffer of the ego's speed
    (legality_map.proposal_kerb_buffer_m: 10 cm below 3.3 m/s, 30 cm at 13.3-16.7 m/s) after being clear of it
    (stage 2b's rule; states past the route's end count as clear). All False without a buffer."""
    buffer = None if legality_map is None else legality_map.kerb_buffer_at(observation.ego.v)
    if buffer is None:
        return np.zeros(len(states), bool)
    clear = buffer.boxes_inside(footprint_corners(states, observation.vehicle))
    past = past_route_end(bumper_travel(states, observation.vehicle), observation)
    if past is not None:
        clear = clear | past  # the map may end there (legality.past_route_end)
    first_clear = np.argmax(clear, axis=1)
    after = np.arange(clear.shape[1])[None] >= first_clear[:, None]
    return clear.any(axis=1) & (~clear & after).any(axis=1)


def candidate_set(observation: Observation, proposal: Trajectory, config, path_ok: bool = True) -> Candidates:
    """Stage 3: Werling's candidates on the route, then (``path_ok``: the proposal failed no
    PATH_CAUSES) slower ones on the proposal's own path."""
    steps = max(len(proposal) - 1, 1)
    candidates, _ = generate_candidates(observation, steps, proposal.dt, off=config.off)
    if path_ok and config.uses(PROPOSAL_PATH):
        candidates = with_proposal_path(candidates, proposal_path_candidates(proposal.states, observation, proposal.dt))
    return candidates


def finite_reference(proposal: Trajectory, observation: Observation) -> np.ndarray:
    """The proposal's states (T, 7) for the eq. 6 distance, with every state that holds a NaN or
    inf replaced by the ego's constant-speed straight-line motion at that time (m, rad, m/s)."""
    states = np.asarray(proposal.states, dtype=float)
    bad = ~np.isfinite(states).all(axis=1)
    if not bad.any():
        return states
    ego = observation.ego
    t = np.arange(len(states)) * proposal.dt
    ref = np.zeros_like(states)
    ref[:, 0] = ego.x + ego.v * t * np.cos(ego.theta)
    ref[:, 1] = ego.y + ego.v * t * np.sin(ego.theta)
    ref[:, 2] = ego.theta
    ref[:, 3] = ego.v
    return np.where(bad[:, None], ref, np.nan_to_num(states))


def _executed(proposal: Trajectory, states) -> Trajectory:
    """A candidate's states (T, 7) as the trajectory to execute, on the proposal's clock."""
    return Trajectory(t0=proposal.t0, dt=proposal.dt, states=states.copy())
