"""The fallback layer's decision for one step (the paper's Sec. III-C, Fig. 1), in numbered stages.

1. predict the agents (the context's predictor);
2. check the proposal: dynamic feasibility (COMFORT), legality, collision likelihood; if it passes
   it runs unchanged ('feasible');
3. generate the Werling candidates from the ego's state (candidates.py);
4. cheap filters: comfort / physical feasibility and legality of every candidate (filters.py);
5. select (eq. 6): the feasible candidate closest in L2 to the proposal, collision-checked lazily
   (selection.py), labelled 'fallback';
6. emergency: when none is feasible, the least-harmful stop (emergency.py), labelled 'emergency'.
"""

from __future__ import annotations

from sncosim.fallback.candidates import EMERGENCY_STOP, generate_candidates
from sncosim.fallback.checks import ALL_CAUSES, failed_checks
from sncosim.fallback.collision import LazyCollisionCheck
from sncosim.fallback.context import FallbackContext
from sncosim.fallback.filters import screen_candidates
from sncosim.types import Decision, Observation, Trajectory


def decide(
    observation: Observation,
    proposal: Trajectory,
    context: FallbackContext,
    *,
    stopped_at: frozenset[str] = frozenset(),
) -> Decision:
    """The layer's decision on ``proposal`` (see the module docstring). ``stopped_at``: from-lanes of
    stop links where the ego already made its full stop (remembered by the caller across steps)."""
    config, legality_map = context.config, context.legality_map
    steps = max(len(proposal) - 1, 1)
    dt = proposal.dt

    # 1 predict the agents
    forecast = context.predictor.predict(observation.agents, steps, dt)

    # 2 check the proposal
    proposal_failures = failed_checks(proposal.states[None], dt, observation, forecast, config, legality_map,
                                      stopped_at=stopped_at)
    failed = tuple(cause for cause in ALL_CAUSES if proposal_failures[cause][0])
    if not failed:
        return Decision(label="feasible", failed_checks=(), executed=proposal, proposal=proposal)

    # 3 generate candidates
    candidates, _ = generate_candidates(observation, steps, dt, off=config.off)

    # 4 cheap filters
    screen = screen_candidates(candidates, dt, observation, config, legality_map, stopped_at)
    collisions = LazyCollisionCheck(candidates.states, observation.vehicle, forecast, config.collision,
                                    enabled=config.uses("collision"))

    # 5 select (eq. 6)
    chosen = context.selector.select(proposal.states, screen, collisions)
    if chosen is not None:
        return Decision("fallback", failed, _executed(proposal, candidates.states[chosen]), proposal,
                        str(candidates.family[chosen]))

    # 6 emergency
    chosen = context.emergency.choose(candidates, screen, collisions)
    return Decision("emergency", failed, _executed(proposal, candidates.states[chosen]), proposal, EMERGENCY_STOP)


def _executed(proposal: Trajectory, states) -> Trajectory:
    """A candidate's states (T, 7) as the trajectory to execute, on the proposal's clock."""
    return Trajectory(t0=proposal.t0, dt=proposal.dt, states=states.copy())
