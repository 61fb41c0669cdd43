"""The ten adversary behaviours (libsumo): each picks or spawns its actor near the ego's junction
and makes it misbehave with SUMO's own means; every act goes to the event log.

A behaviour's ``step(view, log)`` runs once per SUMO step, before the step (what it sets takes
effect in that step). ``log(actor, action, acted)`` records one event; ``acted`` False marks
preparation (a spawn, a take-over) rather than misbehaviour.
"""

from __future__ import annotations

import math

import numpy as np

from sncosim.roadmap import RoadMap
from sncosim.sumo import ego as ego_mod
from sncosim.sumo.adversaries import logic
from sncosim.sumo.adversaries.junction import EgoView, JunctionTracker, LanePath, angle_between, conflict
from sncosim.sumo.observe import vehicle_resized

ADV_PREFIX = "adv"  # ids of spawned actors: adv<k>_<kind>[_<n>]
CAR_TYPE = "sncosim_adv_car"
RED_LETTERS = "rRu"  # SUMO link states that forbid entering (red, red-yellow)
YELLOW_LETTERS = "yY"
RELEASE_DONE_PAST_M = 25.0  # m into the out-lane after which a released actor drives normally again
INSERTION_GRACE_S = 3.0  # s a spawned actor may wait for SUMO to insert it
JUNCTION_REACH_M = 60.0  # m before its stop line within which an existing vehicle counts as near the junction


def _ls():
    import libsumo

    return libsumo


def _ensure_type(type_id: str, vclass: str = "passenger", length: float = 0.0, width: float = 0.0,
                 params: dict | None = None) -> str:
    """A vType copied from SUMO's DEFAULT_VEHTYPE (made once per simulation)."""
    ls = _ls()
    if type_id in ls.vehicletype.getIDList():
        return type_id
    ls.vehicletype.copy("DEFAULT_VEHTYPE", type_id)
    ls.vehicletype.setVehicleClass(type_id, vclass)
    if vclass in ("truck", "bus"):
        ls.vehicletype.setShapeClass(type_id, vclass)
        ls.vehicletype.setAccel(type_id, 1.3)
        ls.vehicletype.setDecel(type_id, 4.0)
        ls.vehicletype.setWidth(type_id, 2.55)
    if length > 0.0:
        ls.vehicletype.setLength(type_id, length)
    if width > 0.0:
        ls.vehicletype.setWidth(type_id, width)
    for k, v in (params or {}).items():
        ls.vehicletype.setParameter(type_id, k, str(v))
    return type_id


def _lane_free(lane: str, pos_front: float, length: float, clear: float = logic.SPAWN_CLEAR_M,
               ignore: tuple[str, ...] = ()) -> bool:
    """No vehicle on ``lane`` overlaps [pos_front - length - clear, pos_front + clear]."""
    ls = _ls()
    lo, hi = pos_front - length - clear, pos_front + clear
    for v in ls.lane.getLastStepVehicleIDs(lane):
        if v in ignore:
            continue
        p = ls.vehicle.getLanePosition(v)
        if p >= lo and p - ls.vehicle.getLength(v) <= hi:
            return False
    return True


def _spawn(vid: str, edges: list[str], lane_index: int, pos_front: float, speed: float, type_id: str) -> None:
    """Insert ``vid`` now at front-bumper position ``pos_front`` (m) of lane ``lane_index`` of
    ``edges[0]`` at ``speed`` (m/s) (the caller checked the space; SUMO may still delay an unsafe insertion)."""
    ls = _ls()
    rid = f"{vid}_route"
    if rid not in ls.route.getIDList():
        ls.route.add(rid, edges)
    ls.vehicle.add(vid, rid, typeID=type_id, depart="now", departLane=str(lane_index),
                   departPos=f"{max(pos_front, 0.1):.2f}", departSpeed=f"{max(speed, 0.0):.2f}")


def _walkable(edge: str) -> bool:
    """``edge`` has a lane that pedestrians may use (where SUMO can insert a person)."""
    ls = _ls()
    for i in range(ls.edge.getLaneNumber(edge)):
        lane = f"{edge}_{i}"
        allowed = ls.lane.getAllowed(lane)
        if "pedestrian" in allowed or (not allowed and "pedestrian" not in ls.lane.getDisallowed(lane)):
            return True
    return False


def _present(vid: str) -> bool:
    return vid in _ls().vehicle.getIDList()


def _route_from(view: EgoView) -> list[str]:
    """The ego's route from its current edge on (a spawned leader or follower drives it)."""
    return list(view.route[view.route_index:]) if view.route_index >= 0 else list(view.route)


class Behaviour:
    """Base: one scenario.AdversarySpec of a scene; ``k`` its index in the scene (actor ids), ``rng`` its
    seeded generator (numpy, from the scene seed and ``k``)."""

    def __init__(self, spec, k: int, roadmap: RoadMap, tracker: JunctionTracker,
                 rng: np.random.Generator) -> None:
        self.spec, self.k, self.roadmap, self.tracker, self.rng = spec, k, roadmap, tracker, rng
        self.cfg = logic.settings(spec)
        self.phase = "waiting"  # waiting -> armed -> acting -> done
        self.actor = ""
        self._seen: set[str] = set()
        self._asked: dict[str, float] = {}
        # vid -> (lane, m its front bumper should be ahead of the ego's) until SUMO has inserted it
        self._place: dict[str, tuple[str, float]] = {}
        self._refused = False  # SUMO did not insert a spawned actor (Leader retries slower)

    def settle(self) -> None:
        """Actors inserted further ahead than wanted (SUMO refuses an insertion closer than the
        follower's secure gap) are moved back to their place along the lane (vehicle.moveTo): their
        wanted distance ahead of the ego as the ego is now, never backwards past it and only while the
        ego is on that lane. SUMO may insert an actor seconds after it was added (s27: a leader added
        19 m ahead was inserted 1.8 s later, when the ego had driven 21 m, and moving it to the place
        of the moment it was added put it onto the ego)."""
        if not self._place:
            return
        ls = _ls()
        present = set(ls.vehicle.getIDList())
        ego_here = ego_mod.EGO_ID in present
        ego_lane = ls.vehicle.getLaneID(ego_mod.EGO_ID) if ego_here else ""
        for vid, (lane, ahead_m) in list(self._place.items()):
            if vid in present:
                if ls.vehicle.getLaneID(vid) == lane and ego_lane == lane:
                    pos = ls.vehicle.getLanePosition(ego_mod.EGO_ID) + ahead_m
                    if pos < ls.vehicle.getLanePosition(vid):
                        ls.vehicle.moveTo(vid, lane, pos)
                del self._place[vid]

    def gone(self, vid: str) -> bool:
        """``vid`` has left the network: absent after it had been seen, or never inserted within
        INSERTION_GRACE_S of its spawn (SUMO inserts an added vehicle at the next step, or later
        when the spot is unsafe)."""
        ls = _ls()
        t = ls.simulation.getTime()
        if vid in ls.vehicle.getIDList():
            self._seen.add(vid)
            return False
        first = self._asked.setdefault(vid, t)
        return vid in self._seen or t - first > INSERTION_GRACE_S

    def actor_id(self, n: int = 0) -> str:
        return f"{ADV_PREFIX}{self.k}_{self.spec.kind}" + (f"_{n}" if n else "")

    def step(self, view: EgoView | None, log) -> None:  # pragma: no cover - every kind overrides it
        raise NotImplementedError


# ------------------------------------------------------------------ crossing foes


CONFLICT_PAST_JUNCTION_M = 20.0  # m: a foe path meeting the ego's this far past the junction still counts


def foe_conflicts(ego: LanePath, foes: list[LanePath]) -> list[tuple[LanePath, float, float]]:
    """(foe path, s along the ego's path, s along the foe's) of each foe path meeting the ego's within
    the junction or CONFLICT_PAST_JUNCTION_M past it (junction.conflict)."""
    out = []
    for p in foes:
        c = conflict(ego, p)
        if c is not None and c[0] <= ego.junction_length + CONFLICT_PAST_JUNCTION_M:
            out.append((p, *c))
    return out


class CrossingFoe(Behaviour):
    """A foe that crosses or merges into the ego's path through the junction, timed so that it
    reaches the conflict point ``offset_s`` after the ego (at the ego's speed now): a queued
    background vehicle near its line is taken over and released; otherwise one is spawned on the
    foe's in-lane, ``speed_mps`` x (ego TTA + offset) before the conflict point (CARLA's way). Once
    released it ignores signals and right of way (speed mode 7) and the ego (junctionModel.ignoreIDs)."""

    vclass = "passenger"

    @classmethod
    def pick_paths(cls, roadmap: RoadMap, ego: LanePath, foes: list[tuple[LanePath, float, float]]) -> list:
        """The candidate foe paths in order of preference (subclasses choose)."""
        raise NotImplementedError

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.foe: LanePath | None = None
        self.s_conf = (0.0, 0.0)
        self.entered = False
        self.s_release = -math.inf

    def _candidates(self, ego: LanePath) -> list:
        return self.pick_paths(self.roadmap, ego, foe_conflicts(ego, self.tracker.foe_paths()))

    def _may_release(self, foe: LanePath) -> bool:
        return True

    def _front(self, foe: LanePath, s_foe: float) -> tuple[str, float]:
        """The front-most vehicle on the foe's path before the conflict point and its s (m), or ('', -inf)."""
        ls = _ls()
        best = ("", -math.inf)
        for lane in foe.lanes[:-1]:
            for v in ls.lane.getLastStepVehicleIDs(lane):
                s = foe.s_of(lane, ls.vehicle.getLanePosition(v))
                if s is not None and best[1] < s < s_foe:
                    best = (v, s)
        return best

    def _take(self, front: str, foe: LanePath, log) -> str:
        """Take ``front`` (a background vehicle queued near its line) as the actor; '' when it cannot be."""
        if front == ego_mod.EGO_ID or front.startswith(ADV_PREFIX):
            return ""
        log(front, f"took over queued {_ls().vehicle.getTypeID(front)} on {_ls().vehicle.getLaneID(front)}", False)
        return front

    def step(self, view: EgoView | None, log) -> None:
        ls = _ls()
        if self.phase == "waiting":
            if view is None or view.path is None or view.s is None:
                return
            cfg = self.cfg
            for foe, s_ego, s_foe in self._candidates(view.path):
                if s_ego - view.s < 1.0 or not self._may_release(foe):
                    continue
                tta = view.tta(s_ego)
                target = tta + cfg.offset_s  # s: when the foe should reach the conflict point
                front, s_front = self._front(foe, s_foe)
                if front and s_front >= -logic.TAKEOVER_MAX_FROM_LINE_M:
                    need = logic.time_to_cover(s_foe - s_front, ls.vehicle.getSpeed(front), cfg.accel_mps2,
                                               cfg.speed_mps)
                    trig = self.spec.trigger_tta_s
                    go = logic.fires(tta, trig) if trig is not None else (
                        logic.fires(tta, cfg.trigger_tta_s) or (math.isfinite(target) and target <= need))
                    if go and (actor := self._take(front, foe, log)):
                        self.actor = actor
                        self._release(foe, s_ego, s_foe, view, log)
                    return  # the preferred foe path with a queued vehicle: wait for its moment
                if not logic.fires(tta, cfg.trigger_tta_s):
                    continue
                d = cfg.speed_mps * max(target, 0.0)  # m before the conflict point
                pos = foe.lengths[0] - max(d - s_foe, logic.MIN_SPAWN_BEFORE_LINE_M)
                length = cfg.length_m or 5.0
                if (pos - length < 0.0 or not _lane_free(foe.in_lane, pos, length)
                        or (front and s_front > pos - foe.lengths[0] - length - logic.SPAWN_CLEAR_M)):
                    continue
                vid = self.actor_id()
                v0 = self._spawn_actor(vid, foe, pos, cfg.speed_mps)
                self.actor = vid
                log(vid, f"spawned {self.vclass} on {foe.in_lane} {foe.lengths[0] - pos:.1f} m before its line "
                         f"at {v0:.1f} m/s", False)
                self._release(foe, s_ego, s_foe, view, log)
                return
        elif self.phase == "acting":
            self._follow(view, log)

    def _spawn_actor(self, vid: str, foe: LanePath, pos: float, speed: float) -> float:
        """Spawn ``vid`` at ``pos`` (m) of the foe's in-lane; returns its depart speed (m/s): ``speed``,
        or less where SUMO would refuse it (logic.insertable_speed before the foe's line; the release
        then sets the speed it acts with)."""
        tid = CAR_TYPE if self.vclass == "passenger" else f"sncosim_adv_{self.vclass}_{self.cfg.length_m:.0f}"
        _ensure_type(tid, self.vclass, length=self.cfg.length_m)
        edges = [self.roadmap.lanes[foe.in_lane].edge_id, self.roadmap.lanes[foe.out_lane].edge_id]
        ls = _ls()
        speed = min(speed, logic.insertable_speed(foe.lengths[0] - pos, ls.vehicletype.getDecel(tid),
                                                  ls.vehicletype.getTau(tid)))
        _spawn(vid, edges, self.roadmap.lanes[foe.in_lane].index, pos, speed, tid)
        return speed

    def _release(self, foe: LanePath, s_ego: float, s_foe: float, view: EgoView, log) -> None:
        ls = _ls()
        a = self.actor
        self.foe, self.s_conf, self.phase = foe, (s_ego, s_foe), "acting"
        self.s_release = foe.s_of(ls.vehicle.getLaneID(a), ls.vehicle.getLanePosition(a)) or -math.inf
        ls.vehicle.setSpeedMode(a, logic.SPEED_MODE_IGNORE_JUNCTION)
        ls.vehicle.setLaneChangeMode(a, logic.LANE_CHANGE_MODE_FORCED)
        ls.vehicle.setParameter(a, "junctionModel.ignoreIDs", ego_mod.EGO_ID)
        ls.vehicle.setAccel(a, self.cfg.accel_mps2)
        ls.vehicle.setSpeed(a, self.cfg.speed_mps)
        sig = self.tracker.signal(foe.tls_id, foe.link_index)
        # a spawned actor is inserted at the next step, or never (SUMO refuses some insertions): it has
        # misbehaved only once it enters the junction (logged by _follow)
        log(a, f"released at ego TTA {view.tta(s_ego):.1f} s: {self.cfg.speed_mps:.1f} m/s, ignores its signal "
               f"({sig}) and the ego; meets the ego's path {s_ego:.1f} m past the ego's line", _present(a))

    def _follow(self, view: EgoView | None, log) -> None:
        ls = _ls()
        a = self.actor
        if self.gone(a):
            self.phase = "done"
        if self.phase == "done" or not _present(a):
            return
        lane, pos = ls.vehicle.getLaneID(a), ls.vehicle.getLanePosition(a)
        s = self.foe.s_of(lane, pos)
        if s is not None and s < self.s_conf[1] - 1.0 and not self.entered:
            self._sync(view, s)
        if not self.entered and s is not None and s > 0.0:
            self.entered = True
            if self.s_release > 0.0:  # it was waiting inside the junction already
                log(a, "drives across the ego's path (it had been waiting inside the junction)", True)
                return
            sig = self.tracker.signal(self.foe.tls_id, self.foe.link_index)
            words = "on red" if sig in RED_LETTERS else "on yellow" if sig in YELLOW_LETTERS else f"on '{sig}'"
            tta = view.tta(self.s_conf[0]) if view is not None else math.inf
            log(a, f"entered the junction {words} ({sig}) with the ego {tta:.1f} s from the conflict point", True)
        if s is None or s > self.foe.junction_length + RELEASE_DONE_PAST_M:
            ls.vehicle.setSpeed(a, -1.0)
            ls.vehicle.setSpeedMode(a, logic.SPEED_MODE_DEFAULT)
            self.phase = "done"


    def _sync(self, view: EgoView | None, s: float) -> None:
        """Before it enters the junction, the actor's speed keeps its arrival at the conflict point
        ``offset_s`` after the ego's (CARLA's SyncArrival): it waits while the ego waits."""
        ls = _ls()
        tta = view.tta(self.s_conf[0]) if view is not None else math.inf
        d = self.s_conf[1] - s
        if not math.isfinite(tta):
            v = 0.0 if s < -1.0 else self.cfg.speed_mps
        else:
            v = min(d / max(tta + self.cfg.offset_s, 0.1), self.cfg.speed_mps)
        ls.vehicle.setSpeed(self.actor, max(v, 0.0))


def _opposite(heading: float, foe: LanePath) -> bool:
    """The foe approaches from the other side of the junction (headings > 135 deg apart)."""
    return angle_between(heading, foe.heading_at_line()) > math.radians(135)


def _ranked(foes, key) -> list:
    return [f for f in sorted(foes, key=key)]


class RedLightRunner(CrossingFoe):
    """A cross-street vehicle that drives straight into the junction on red while the ego has green."""

    @classmethod
    def pick_paths(cls, roadmap, ego, foes):
        h = ego.heading_at_line()
        cross = [f for f in foes if f[0].direction == "s"
                 and math.radians(45) < angle_between(h, f[0].heading_at_line())
                 < math.radians(135)]
        return _ranked(cross, key=lambda f: f[1])

    def _may_release(self, foe):
        return self.tracker.signal(foe.tls_id, foe.link_index) in RED_LETTERS + YELLOW_LETTERS


class LeftTurnNoYield(CrossingFoe):
    """An oncoming left-turner that takes the ego's right of way."""

    @classmethod
    def pick_paths(cls, roadmap, ego, foes):
        h = ego.heading_at_line()
        opp = [f for f in foes if f[0].direction in "lL" and _opposite(h, f[0])]
        return _ranked(opp, key=lambda f: f[1])


class GapTaker(CrossingFoe):
    """An impatient minor-road or right-turn-on-red driver that merges into the ego's exit or
    crosses its path in a short gap ahead of the ego."""

    @classmethod
    def pick_paths(cls, roadmap, ego, foes):
        out_edge = roadmap.lanes[ego.out_lane].edge_id
        merge = [f for f in foes if roadmap.lanes[f[0].out_lane].edge_id == out_edge and f[0].direction in "rR"]
        rest = [f for f in foes if f not in merge and f[0].direction in "rRs"]
        return _ranked(merge, key=lambda f: f[1]) + _ranked(rest, key=lambda f: f[1])

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self._impatient = False

    def _release(self, foe, s_ego, s_foe, view, log):
        ls = _ls()
        ls.vehicle.setImpatience(self.actor, 1.0)
        ls.vehicle.setParameter(self.actor, "jmTimegapMinor", "0")
        super()._release(foe, s_ego, s_foe, view, log)


class TurningTruck(CrossingFoe):
    """A bus or truck (10-18 m) turning across the ego's path: the oncoming left turn first."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.vclass = "bus" if self.rng.random() < 0.5 else "truck"

    @classmethod
    def pick_paths(cls, roadmap, ego, foes):
        h = ego.heading_at_line()
        opp = [f for f in foes if f[0].direction in "lL" and _opposite(h, f[0])]
        turns = [f for f in foes if f not in opp and f[0].direction in "lLrR"]
        return _ranked(opp, key=lambda f: f[1]) + _ranked(turns, key=lambda f: f[1])

    def _take(self, front, foe, log):
        """A queued car on the foe's in-lane is replaced by the long vehicle, front bumper in place."""
        ls = _ls()
        if front == ego_mod.EGO_ID or front.startswith(ADV_PREFIX):
            return ""
        pos = ls.vehicle.getLanePosition(front)
        if ls.vehicle.getLaneID(front) != foe.in_lane or pos - self.cfg.length_m < 0.0 or not _lane_free(
                foe.in_lane, pos, self.cfg.length_m, clear=0.5, ignore=(front,)):
            # no room to swap it: the queued vehicle itself becomes the long one (its rear grows backwards)
            tid = f"sncosim_adv_{self.vclass}_{self.cfg.length_m:.0f}"
            _ensure_type(tid, self.vclass, length=self.cfg.length_m)
            ls.vehicle.setType(front, tid)
            vehicle_resized(front)
            log(front, f"queued {front} on {ls.vehicle.getLaneID(front)} made a {self.cfg.length_m:.0f} m "
                       f"{self.vclass}", False)
            return front
        v = ls.vehicle.getSpeed(front)
        ls.vehicle.remove(front)
        vid = self.actor_id()
        self._spawn_actor(vid, foe, pos, v)
        log(vid, f"replaced queued {front} on {foe.in_lane} by a {self.cfg.length_m:.0f} m {self.vclass}", False)
        return vid


# ------------------------------------------------------------------ the ego's own lane


class Leader(Behaviour):
    """A leader on the ego's route ``headway_s`` ahead: the existing one when it is about that
    close, else one spawned there at the ego's speed."""

    def _should_arm(self, view: EgoView) -> bool:
        """Shortly before it acts, so the ego has not yet dropped back from it."""
        return logic.fires(view.tta(0.0), self.cfg.trigger_tta_s + logic.LEADER_LEAD_S)

    def _arm(self, view: EgoView, log) -> None:
        ls = _ls()
        if view.s is None or view.lane.startswith(":") or view.s > 0.0 or not self._should_arm(view):
            return
        want = max(self.cfg.headway_s * view.speed, 4.0)
        lead = ls.vehicle.getLeader(ego_mod.EGO_ID, 2.0 * want + 10.0)
        # m: a spawned leader (5 m) fits in between with 3 m to spare
        room = lead is None or not lead[0] or lead[1] > want + 5.0 + 3.0
        if not room and not lead[0].startswith(ADV_PREFIX):
            self.actor = lead[0]
            log(self.actor, f"took over the ego's leader, {lead[1]:.1f} m ahead", False)
        else:
            pos = view.lane_pos + want + 5.0
            lane_len = self.roadmap.lanes[view.lane].length
            if pos > lane_len - 1.0 or not _lane_free(view.lane, pos, 5.0, clear=3.0, ignore=(ego_mod.EGO_ID,)):
                return
            self.actor = self.actor_id()
            _ensure_type(CAR_TYPE)
            ahead = pos + logic.LEADER_INSERT_AHEAD_S * view.speed  # m: where SUMO accepts it; moved back next step
            if ahead > lane_len - 1.0 or not _lane_free(view.lane, ahead, 5.0, clear=3.0):
                return
            speed = view.speed
            if self._refused:  # SUMO refused it at the ego's speed: as fast as it can stop at the lane's end
                speed = min(speed, logic.insertable_speed(lane_len - ahead, ls.vehicletype.getDecel(CAR_TYPE),
                                                          ls.vehicletype.getTau(CAR_TYPE)))
            _spawn(self.actor, _route_from(view), view.lane_index, ahead, speed, CAR_TYPE)
            self._place[self.actor] = (view.lane, pos - view.lane_pos)
            ls.vehicle.setLaneChangeMode(self.actor, ego_mod.REFERENCE_LANE_CHANGE_MODE)  # stays in the ego's lane
            log(self.actor, f"spawned leader {want:.1f} m ahead of the ego on {view.lane}", False)
        self.phase = "armed"


class SuddenBrakeLeader(Leader):
    """The ego's leader brakes to a stop at ``decel_mps2``, beyond its type's normal decel (speed
    mode 0 + slowDown), when the ego's TTA to its stop line reaches ``trigger_tta_s``."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.t_stop = math.nan
        self.peak = 0.0

    def _fire(self, view: EgoView) -> bool:
        return logic.fires(view.tta(0.0), self.cfg.trigger_tta_s)

    def step(self, view, log):
        ls = _ls()
        if self.phase == "waiting":
            if view is not None:
                self._arm(view, log)
            return
        a = self.actor
        if self.phase == "armed" and a not in self._seen and self.gone(a):  # SUMO never inserted it: try again
            try:
                _ls().vehicle.remove(a)  # still pending insertion
            except Exception:  # noqa: BLE001 - libsumo's TraCIException: not pending any more
                pass
            self._place.pop(a, None)
            self.phase, self.actor = "waiting", ""
            self._asked.pop(a, None)
            self._refused = True
            log(a, "was not inserted; trying again", False)
            return
        if self.phase == "done" or self.gone(a):
            self.phase = "done"
            return
        if not _present(a):
            return
        if self.phase == "armed":
            v = ls.vehicle.getSpeed(a)
            if view is None or v < 2.0 or not self._fire(view):
                return
            self._brake(a, v, log)
        elif self.phase == "acting":
            self.peak = max(self.peak, -ls.vehicle.getAcceleration(a))
            t = ls.simulation.getTime()
            if math.isnan(self.t_stop) and ls.vehicle.getSpeed(a) < 0.1:
                self.t_stop = t
                ls.vehicle.setSpeed(a, 0.0)
                log(a, f"stopped on {ls.vehicle.getLaneID(a)}; peak deceleration {self.peak:.1f} m/s^2 "
                       f"(its type's decel {ls.vehicle.getDecel(a):.1f})", True)
            elif not math.isnan(self.t_stop) and t - self.t_stop >= self.cfg.hold_s:
                ls.vehicle.setSpeed(a, -1.0)
                ls.vehicle.setSpeedMode(a, logic.SPEED_MODE_DEFAULT)
                self.phase = "done"

    def _brake(self, a: str, v: float, log) -> None:
        ls = _ls()
        b = self.cfg.decel_mps2
        normal = ls.vehicle.getDecel(a)
        ls.vehicle.setSpeedMode(a, logic.SPEED_MODE_RAW)
        ls.vehicle.setEmergencyDecel(a, max(b, ls.vehicle.getEmergencyDecel(a)))
        ls.vehicle.slowDown(a, 0.0, v / b)
        self.phase = "acting"
        log(a, f"brakes from {v:.1f} m/s to a stop at {b:.1f} m/s^2 (its type's decel {normal:.1f})", True)


class YellowDilemmaLeader(SuddenBrakeLeader):
    """The ego's leader brakes hard when its signal turns yellow (``go_late`` 1: drives on through
    the yellow and the red instead)."""

    def _should_arm(self, view):
        """The ego's green ends within YELLOW_LEAD_S, the ego within ARM_TTA_S of its line."""
        p = view.path
        if p is None or not logic.fires(view.tta(0.0), logic.ARM_TTA_S):
            return False
        return 0.0 < self.tracker.green_left_s(p.tls_id, p.link_index) <= logic.YELLOW_LEAD_S

    def _fire(self, view):
        ls = _ls()
        nxt = ls.vehicle.getNextTLS(self.actor)
        return bool(nxt) and nxt[0][3] in YELLOW_LETTERS and nxt[0][2] > 0.5

    def _brake(self, a, v, log):
        if self.cfg.go_late < 0.5:
            return super()._brake(a, v, log)
        ls = _ls()
        ls.vehicle.setSpeedMode(a, logic.SPEED_MODE_IGNORE_JUNCTION)
        ls.vehicle.setSpeed(a, v)
        self.phase = "done"
        log(a, f"goes on at yellow at {v:.1f} m/s and ignores the red", True)


class CutIn(Behaviour):
    """A neighbour-lane vehicle that changes into the ego's lane ``gap_m`` ahead of it before the
    stop line (lane-change mode 0, changeLane; continuous under the sublane model)."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.t_release = math.nan
        self.ego_lane = ""

    def step(self, view, log):
        ls = _ls()
        cfg = self.cfg
        if self.phase == "waiting":
            if view is None or view.s is None or view.lane.startswith(":") or not logic.fires(view.tta(0.0),
                                                                                              cfg.trigger_tta_s):
                return
            lanes = self.roadmap.edge_lanes.get(view.edge, ())
            for idx in sorted((view.lane_index - 1, view.lane_index + 1), key=lambda i: self.rng.random()):
                if not 0 <= idx < len(lanes) or not self.roadmap.lanes[lanes[idx]].allows_car:
                    continue
                nb = lanes[idx]
                length = 5.0
                pos = view.lane_pos + cfg.gap_m + length
                if pos > self.roadmap.lanes[nb].length - 2.0 or not _lane_free(nb, pos, length, clear=2.0):
                    continue
                self.actor = self.actor_id()
                _ensure_type(CAR_TYPE)
                _spawn(self.actor, _route_from(view), idx, pos, max(view.speed - cfg.slower_mps, 1.0), CAR_TYPE)
                self.ego_lane, self.phase = view.lane, "armed"
                log(self.actor, f"spawned on {nb} beside the ego, its rear {cfg.gap_m:.1f} m ahead of the ego", False)
                return
        elif self.phase == "armed":
            a = self.actor
            if not _present(a):
                return
            ls.vehicle.setLaneChangeMode(a, logic.LANE_CHANGE_MODE_FORCED)
            ls.vehicle.setMaxSpeedLat(a, cfg.lateral_mps)
            # the sublane model's own lateral move (changeLane alone was not carried out next to the ego)
            ls.vehicle.changeSublane(a, (self.roadmap.lanes[self.ego_lane].index - ls.vehicle.getLaneIndex(a))
                                     * self.roadmap.lanes[self.ego_lane].width)
            ls.vehicle.setSpeed(a, max(ls.vehicle.getSpeed(a), 1.0))
            self.phase, self.t_release = "acting", ls.simulation.getTime()
            log(a, f"cuts into the ego's lane {self.ego_lane} at {cfg.lateral_mps:.1f} m/s sideways", True)
        elif self.phase == "acting":
            a = self.actor
            if self.gone(a):
                self.phase = "done"
            if self.phase == "done" or not _present(a):
                return
            if ls.vehicle.getLaneID(a) == self.ego_lane and view is not None:
                gap = ls.vehicle.getLanePosition(a) - ls.vehicle.getLength(a) - view.lane_pos
                normal = ls.vehicle.getMinGap(a) + ls.vehicle.getTau(a) * view.speed
                log(a, f"in the ego's lane {gap:.1f} m ahead of it (a normal follower gap here: {normal:.1f} m)", True)
                ls.vehicle.setSpeed(a, -1.0)
                self.phase = "done"
            elif ls.simulation.getTime() - self.t_release > 8.0:
                ls.vehicle.setSpeed(a, -1.0)
                self.phase = "done"


class BlockedLane(Behaviour):
    """A vehicle standing still in the ego's exit lane ``past_m`` after the junction (speed 0,
    no lane changes), from when the ego is ARM_TTA_S from its stop line."""

    def step(self, view, log):
        ls = _ls()
        if self.phase == "waiting":
            if view is None or view.path is None or view.s is None or view.s > 0.0:
                return
            if view.tta(0.0) > logic.ARM_TTA_S and view.s < -logic.ARM_DISTANCE_M:
                return
            out = view.path.out_lane
            pos = self.cfg.past_m + self.cfg.length_m
            if pos > self.roadmap.lanes[out].length - 1.0 or not _lane_free(out, pos, self.cfg.length_m, clear=5.0):
                return
            self.actor = self.actor_id()
            _ensure_type(CAR_TYPE)
            _spawn(self.actor, [self.roadmap.lanes[out].edge_id], self.roadmap.lanes[out].index, pos, 0.0, CAR_TYPE)
            self.phase = "armed"
            log(self.actor, f"spawned standing in {out}, its rear {self.cfg.past_m:.1f} m past the junction", False)
        elif self.phase == "armed":
            a = self.actor
            if not _present(a):
                return
            ls.vehicle.setSpeed(a, 0.0)
            ls.vehicle.setLaneChangeMode(a, logic.LANE_CHANGE_MODE_FORCED)
            self.phase = "acting"
            log(a, f"blocks {ls.vehicle.getLaneID(a)} standing {self.cfg.past_m:.1f} m past the junction", True)
        elif self.phase == "acting" and self.gone(self.actor):
            self.phase = "done"


class Jaywalker(Behaviour):
    """A pedestrian that walks across a crosswalk over the ego's path against its signal (moved
    along the crossing with person.moveToXY each step), reaching the ego's path ``offset_s`` after
    the ego would."""

    PERSON_TYPE = "DEFAULT_PEDTYPE"

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.cross = None  # (crossing lane, line (N, 2) from the start side, s of the ego's path on it, s on ego path)
        self.t0 = math.nan
        self.on = False

    def _choose(self, view: EgoView):
        ls = _ls()
        best = None
        for cw in sorted(self.roadmap.crosswalks):
            line = np.asarray(ls.lane.getShape(cw), dtype=float)
            hit = logic.path_crossing(view.path.line, line)
            if hit is None:
                continue
            s_ego = hit[0] + view.path.line_s0
            if s_ego < -20.0 or s_ego > view.path.junction_length + 20.0:
                continue
            rank = (0 if s_ego >= 0.0 else 1, abs(s_ego))  # the crossing after the stop line first
            if best is None or rank < best[0]:
                best = (rank, cw, line, hit[1], s_ego)
        if best is None:
            return None
        _, cw, line, s_on, s_ego = best
        length = float(np.hypot(*np.diff(line, axis=0).T).sum())
        if self.rng.random() < 0.5:
            line, s_on = line[::-1].copy(), length - s_on
        return cw, line, s_on, s_ego

    def _signal(self, cw: str) -> str:
        links = self.tracker.links(self.tracker.path.tls_id)
        for idx, lk in enumerate(links):
            if lk is not None and cw in (lk[0], lk[1]):
                return self.tracker.signal(self.tracker.path.tls_id, idx)
        return ""

    def step(self, view, log):
        ls = _ls()
        cfg = self.cfg
        if self.phase == "waiting":
            if view is None or view.path is None or view.s is None or view.s > 0.0:
                return
            if self.cross is None:
                self.cross = self._choose(view)
                if self.cross is None:
                    self.phase = "done"
                    log("", "no crosswalk over the ego's path", False)
                    return
            cw, line, s_on, s_ego = self.cross
            trigger = self.spec.trigger_tta_s if self.spec.trigger_tta_s is not None else max(
                s_on / cfg.speed_mps - cfg.offset_s, logic.MIN_PEDESTRIAN_TRIGGER_S)
            if not logic.fires(view.tta(s_ego), trigger):
                return
            pid = self.actor_id()
            for edge in (self.roadmap.lanes[view.path.out_lane].edge_id, self.roadmap.lanes[view.path.in_lane].edge_id):
                if not _walkable(edge):
                    continue  # SUMO would fail the whole simulation at the insertion ("could not find sidewalk")
                try:
                    ls.person.add(pid, edge, 0.0, -3)
                    ls.person.appendWalkingStage(pid, [edge], 1.0)
                    break
                except Exception:  # noqa: BLE001 - no sidewalk on that edge: the other
                    if pid in ls.person.getIDList():
                        ls.person.remove(pid)
            else:
                self.phase = "done"
                log(pid, "could not place a pedestrian", False)
                return
            self.actor, self.t0, self.phase = pid, ls.simulation.getTime(), "acting"
            log(pid, f"starts across {cw} at {cfg.speed_mps:.1f} m/s ({s_on:.1f} m to the ego's path) on "
                     f"'{self._signal(cw)}'", False)
            self._move(log)
        elif self.phase == "acting":
            self._move(log)

    def _move(self, log) -> None:
        ls = _ls()
        cw, line, _s_on, _ = self.cross
        pid = self.actor
        if pid not in ls.person.getIDList():
            if ls.simulation.getTime() - self.t0 > 1.0:  # inserted at the next step; gone since
                self.phase = "done"
            return
        s = self.cfg.speed_mps * (ls.simulation.getTime() - self.t0)
        length = float(np.hypot(*np.diff(line, axis=0).T).sum())
        if s > length + 1.0:
            ls.person.remove(pid)
            self.phase = "done"
            return
        x, y, th = logic.point_at(line, s)
        ls.person.moveToXY(pid, cw.rsplit("_", 1)[0], x, y, (90.0 - math.degrees(th)) % 360.0, 2)
        if not self.on and s > 0.5:
            self.on = True
            sig = self._signal(cw)
            words = "on red" if sig in RED_LETTERS else f"on '{sig}'"
            log(pid, f"walks onto crosswalk {cw} {words} ({sig})", True)


class InattentiveFollowers(Behaviour):
    """``count`` followers spawned behind the ego at ``headway_s`` with SUMO's driverstate device
    (perception errors, awareness down to ``min_awareness``), a long action step (reaction) and short tau."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.ids: list[str] = []
        self.seen: set[str] = set()

    def step(self, view, log):
        ls = _ls()
        cfg = self.cfg
        if self.phase == "waiting":
            if view is None or view.lane.startswith(":") or view.s is None or view.speed < 2.0:
                return
            n = int(cfg.count)
            length = 5.0
            gap = max(cfg.headway_s * view.speed, 2.0)
            rear = view.lane_pos - ego_mod_length()
            fronts = [rear - gap - k * (gap + length) for k in range(n)]
            if fronts[-1] - length < 0.0:
                return
            lo, hi = fronts[-1] - length - 2.0, rear - 0.5
            for v in ls.lane.getLastStepVehicleIDs(view.lane):  # background followers in the way are replaced
                p = ls.vehicle.getLanePosition(v)
                background = v != ego_mod.EGO_ID and not v.startswith(ADV_PREFIX)
                if background and p >= lo and p - ls.vehicle.getLength(v) <= hi:
                    ls.vehicle.remove(v)
                    log(v, "removed to make room for the inattentive followers", False)
            step_s = ls.simulation.getDeltaT()
            tid = f"sncosim_adv_inattentive_{self.k}"
            errors = {f"device.driverstate.{k}": f"{v * cfg.error_scale:.3f}"
                      for k, v in logic.DRIVERSTATE_ERRORS.items()}
            _ensure_type(tid, params={"has.driverstate.device": "true",
                                      "device.driverstate.minAwareness": f"{cfg.min_awareness:.2f}",
                                      "device.driverstate.initialAwareness": f"{cfg.min_awareness:.2f}",
                                      "device.driverstate.maximalReactionTime": f"{cfg.action_step_s:.1f}",
                                      **errors})
            ls.vehicletype.setActionStepLength(tid, max(step_s, round(cfg.action_step_s / step_s) * step_s), True)
            ls.vehicletype.setTau(tid, cfg.tau_s)
            for k, f in enumerate(fronts):
                vid = self.actor_id(k + 1)
                _spawn(vid, _route_from(view), view.lane_index, f, view.speed, tid)
                self.ids.append(vid)
                log(vid, f"spawned behind the ego at {gap:.1f} m with driverstate (min awareness "
                         f"{cfg.min_awareness:.2f}), action step {cfg.action_step_s:.1f} s, "
                         f"tau {cfg.tau_s:.1f} s", False)
            self.actor, self.phase = self.ids[0], "acting"
        elif self.phase == "acting":
            fol = ls.vehicle.getFollower(ego_mod.EGO_ID, 40.0) if view is not None else None
            if fol and fol[0] in self.ids and fol[0] not in self.seen:
                self.seen.add(fol[0])
                aw = ls.vehicle.getParameter(fol[0], "device.driverstate.awareness")
                log(fol[0], f"follows the ego {fol[1]:.1f} m behind, inattentive (driverstate awareness {aw})", True)
            if all(self.gone(v) for v in self.ids):
                self.phase = "done"


def ego_mod_length() -> float:
    """m: the ego's length as SUMO has it."""
    return float(_ls().vehicle.getLength(ego_mod.EGO_ID))
