"""The fallback layer (the paper's Sec. III-C): check a proposal, substitute the closest feasible candidate.

``decide`` is pure given its inputs: it predicts the agents, checks the proposal for dynamic
feasibility (COMFORT preset), legality and collision likelihood, and when any check fails
generates the Werling candidates, checks each the same way and executes the feasible one
closest in L2 (x, y over all states) to the proposal (eq. 6). Candidates are first checked
with the comfort preset, then, if none passes, with the physical one (label 'fallback' either
way). When none is feasible, the emergency stop that collides latest (then: fails fewest
checks) runs, labelled 'emergency'.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sncosim.fallback import collision as _col
from sncosim.fallback import feasibility as _feas
from sncosim.fallback import legality as _leg
from sncosim.fallback.candidates import generate_candidates
from sncosim.fallback.collision import CollisionConfig, collision_failures
from sncosim.fallback.feasibility import feasibility_failures
from sncosim.fallback.legality import LegalityConfig, legality_failures
from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits
from sncosim.fallback.prediction import Prediction, Predictor, make_predictor
from sncosim.planners.base import PlannerInit, PlannerOutput
from sncosim.roadmap import RoadMap
from sncosim.types import Decision, Observation, Trajectory

ALL_CAUSES = _feas.CAUSES + _leg.CAUSES + _col.CAUSES
COLLISION_CHUNK = 16  # candidates per collision-check batch while searching for the closest feasible one


@dataclass(frozen=True)
class FallbackConfig:
    """Everything the layer's checks use; ``predictor`` is 'ctrv' or 'lane'."""

    feasibility: FeasibilityLimits = COMFORT
    physical: FeasibilityLimits = PHYSICAL
    legality: LegalityConfig = field(default_factory=LegalityConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    predictor: str = "ctrv"


_PREDICTOR_CACHE: dict[tuple[str, int], tuple[object, Predictor]] = {}


def _predictor(name: str, roadmap) -> Predictor:
    key = (name, id(roadmap))
    hit = _PREDICTOR_CACHE.get(key)
    if hit is None or hit[0] is not roadmap:
        if len(_PREDICTOR_CACHE) > 8:
            _PREDICTOR_CACHE.clear()
        hit = (roadmap, make_predictor(name, roadmap))
        _PREDICTOR_CACHE[key] = hit
    return hit[1]


def evaluate(
    states: np.ndarray,
    dt: float,
    obs: Observation,
    roadmap,
    config: FallbackConfig,
    prediction: Prediction,
    limits: FeasibilityLimits | None = None,
    stopped_at: frozenset[str] = frozenset(),
) -> dict[str, np.ndarray]:
    """Every check on ``states`` (N, T, 7): cause name -> (N,) mask of failures (ALL_CAUSES order)."""
    out = feasibility_failures(states, dt, obs.ego, limits or config.feasibility)
    out.update(legality_failures(states, dt, obs, roadmap, config.legality, stopped_at))
    out.update(collision_failures(states, obs.vehicle, prediction, config.collision)[0])
    return out


def _any(masks: dict[str, np.ndarray], n: int) -> np.ndarray:
    bad = np.zeros(n, bool)
    for m in masks.values():
        bad |= m
    return bad


def decide(
    observation: Observation,
    proposal: Trajectory,
    roadmap: RoadMap | None = None,
    config: FallbackConfig = FallbackConfig(),
    *,
    predictor: Predictor | None = None,
    stopped_at: frozenset[str] = frozenset(),
) -> Decision:
    """The layer's decision for one step (see the module docstring)."""
    obs = observation
    steps = len(proposal) - 1
    dt = proposal.dt
    if predictor is None:
        predictor = _predictor(config.predictor, roadmap) if config.predictor == "lane" else make_predictor("ctrv")
    pred = predictor.predict(obs.agents, max(steps, 1), dt)
    fails = evaluate(proposal.states[None], dt, obs, roadmap, config, pred, stopped_at=stopped_at)
    failed = tuple(c for c in ALL_CAUSES if fails[c][0])
    if not failed:
        return Decision(label="feasible", failed_checks=(), executed=proposal, proposal=proposal)

    cands, _ = generate_candidates(obs, max(steps, 1), dt)
    S = cands.states
    n = len(S)
    comfort_bad = _any(feasibility_failures(S, dt, obs.ego, config.feasibility), n)
    phys_masks = feasibility_failures(S, dt, obs.ego, config.physical)
    phys_bad = _any(phys_masks, n)
    emergency = cands.family == "emergency_stop"
    # legality only where it can matter: physically feasible candidates and the emergency stops
    pre = np.flatnonzero(~phys_bad | emergency)
    legal = {k: np.ones(n, bool) for k in _leg.CAUSES}
    for k, v in legality_failures(S[pre], dt, obs, roadmap, config.legality, stopped_at).items():
        legal[k][pre] = v
    bad_legal = _any(legal, n)
    m = min(len(proposal), S.shape[1])
    l2 = ((S[:, :m, :2] - proposal.states[None, :m, :2]) ** 2).sum(axis=(1, 2))
    col_bad = np.zeros(n, bool)
    first_hit = np.full(n, S.shape[1])
    checked = np.zeros(n, bool)

    def collide(idx: np.ndarray) -> None:
        idx = idx[~checked[idx]]
        if len(idx):
            cm, fh = collision_failures(S[idx], obs.vehicle, pred, config.collision)
            col_bad[idx] = _any(cm, len(idx))
            first_hit[idx] = fh
            checked[idx] = True

    # eq. 6, lazily: walk the candidates that pass the cheap checks in order of L2 distance to the
    # proposal and run the (expensive) collision checks chunk by chunk until one passes
    for tier_bad in (comfort_bad, phys_bad):
        order = np.flatnonzero(~tier_bad & ~bad_legal)
        order = order[np.argsort(l2[order], kind="stable")]
        for k in range(0, len(order), COLLISION_CHUNK):
            chunk = order[k : k + COLLISION_CHUNK]
            collide(chunk)
            ok = chunk[~col_bad[chunk]]
            if len(ok):
                i = int(ok[0])
                return Decision("fallback", failed, _traj(proposal, S[i]), proposal, str(cands.family[i]))
    idx = np.flatnonzero(emergency)
    collide(idx)
    n_fail = np.array([sum(int(v[i]) for v in phys_masks.values()) + sum(int(v[i]) for v in legal.values())
                       for i in idx])
    order = np.lexsort((n_fail, -first_hit[idx]))
    i = int(idx[order[0]])
    return Decision("emergency", failed, _traj(proposal, S[i]), proposal, "emergency_stop")


def _traj(proposal: Trajectory, states: np.ndarray) -> Trajectory:
    return Trajectory(t0=proposal.t0, dt=proposal.dt, states=np.array(states))


class FallbackPlanner:
    """Wraps any Planner: its trajectory goes through ``decide`` every step."""

    def __init__(self, base, config: FallbackConfig = FallbackConfig()) -> None:
        self.base = base
        self.config = config
        self.name = f"{base.name}+fallback"
        self.roadmap = None
        self._predictor: Predictor | None = None
        self._stopped: set[str] = set()

    def initialize(self, init: PlannerInit) -> None:
        self.base.initialize(init)
        self.roadmap = init.roadmap
        self._predictor = make_predictor(self.config.predictor, self.roadmap)
        self._stopped = set()

    def _remember_stops(self, obs: Observation) -> None:
        ahead = {lk.from_lane for lk in obs.links_ahead}
        self._stopped &= ahead
        if obs.ego.v < _leg.FULL_STOP_SPEED:
            for lk in obs.links_ahead:
                if lk.state in _leg.STOP_STATES and 0 <= lk.distance <= self.config.legality.stop_zone:
                    self._stopped.add(lk.from_lane)

    def plan(self, observation: Observation) -> PlannerOutput:
        out = self.base.plan(observation)
        self._remember_stops(observation)
        decision = decide(observation, out.trajectory, self.roadmap, self.config, predictor=self._predictor,
                          stopped_at=frozenset(self._stopped))
        return PlannerOutput(trajectory=decision.executed, decision=decision)
