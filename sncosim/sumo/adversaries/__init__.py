"""Adversaries (issue #13): background traffic that misbehaves near the ego's next signalized
junction, one behaviour per kind of ``config.ADVERSARY_KINDS``, and the per-episode controller.

    ADVERSARIES            kind -> behaviour class (sncosim/sumo/adversaries/kinds.py)
    AdversaryController    made per episode from ``scene.adversaries``; ``step()`` once per SUMO
                           step (before it) in both rollouts; ``events`` is the log
    logic                  what intensity means in numbers, when a kind fires (pure)
    can_act                whether a kind has a foe to act with at an approach (the network alone)

An event is (time s, kind, actor id, what it did, acted); ``acted`` False for preparation
(spawning, taking a vehicle over), True for misbehaviour.
"""

from __future__ import annotations

import zlib

import numpy as np

from sncosim.roadmap import RoadMap
from sncosim.sumo.adversaries import kinds
from sncosim.sumo.adversaries.junction import JunctionTracker, lane_path, network_foe_paths

ADVERSARIES: dict[str, type[kinds.Behaviour]] = {
    "red_light_runner": kinds.RedLightRunner,
    "yellow_dilemma_leader": kinds.YellowDilemmaLeader,
    "left_turn_no_yield": kinds.LeftTurnNoYield,
    "gap_taker": kinds.GapTaker,
    "jaywalker": kinds.Jaywalker,
    "sudden_brake_leader": kinds.SuddenBrakeLeader,
    "cut_in": kinds.CutIn,
    "turning_truck": kinds.TurningTruck,
    "blocked_lane": kinds.BlockedLane,
    "inattentive_follower": kinds.InattentiveFollowers,
}

def can_act(kind: str, roadmap: RoadMap, in_lane: str, out_lane: str) -> bool:
    """Whether adversary ``kind`` has someone to act with for an ego driving ``in_lane`` ->
    ``out_lane`` through a signal, judged from the network: a crossing foe needs a foe path of its
    sort (its ``pick_paths``) that meets the ego's (kinds.foe_conflicts); the other kinds act on the
    ego's own lane, or with pedestrians, anywhere. False when the lanes are not connected by a signal."""
    conn = [c for c in roadmap.connections.get(in_lane, ()) if c.to_lane == out_lane and c.tls_id]
    if not conn:
        return False
    cls = ADVERSARIES[kind]
    if not issubclass(cls, kinds.CrossingFoe):
        return True
    c = conn[0]
    ego = lane_path(roadmap, in_lane, c.via, out_lane, c.tls_id, c.link_index)
    return bool(cls.pick_paths(roadmap, ego, kinds.foe_conflicts(ego, network_foe_paths(roadmap, ego))))


AdversaryEvent = tuple[float, str, str, str, bool]  # time s, kind, actor id, what it did, acted


def rng_for(seed: int, k: int, kind: str) -> np.random.Generator:
    """The generator of adversary ``k`` of a scene: from the scene seed, its index and kind."""
    return np.random.default_rng([int(seed), int(k), zlib.crc32(kind.encode())])


class AdversaryController:
    """The adversaries of one episode. ``step()`` before every SUMO step once the ego is on the
    road; a scene without adversaries makes it a no-op (no libsumo call)."""

    def __init__(self, adversaries: tuple, roadmap: RoadMap, seed: int) -> None:
        self.events: list[AdversaryEvent] = []
        self.trackers: dict[str, JunctionTracker] = {}
        self.behaviours = []
        for k, spec in enumerate(adversaries):
            tracker = self.trackers.setdefault(spec.junction, JunctionTracker(roadmap, spec.junction))
            self.behaviours.append(ADVERSARIES[spec.kind](spec, k, roadmap, tracker, rng_for(seed, k, spec.kind)))

    def step(self) -> None:
        """Let every adversary look at the ego and act (effects from the next SUMO step on)."""
        if not self.behaviours:
            return
        import libsumo as ls

        t = float(ls.simulation.getTime())
        views = {j: tr.read() for j, tr in self.trackers.items()}
        for b in self.behaviours:
            def log(actor: str, action: str, acted: bool, b=b) -> None:
                self.events.append((t, b.spec.kind, actor, action, bool(acted)))

            b.settle()
            b.step(views[b.spec.junction], log)

    @property
    def acted(self) -> bool:
        """Whether any adversary actually misbehaved (not only prepared)."""
        return any(e[4] for e in self.events)
