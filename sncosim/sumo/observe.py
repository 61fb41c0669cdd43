"""SUMO state → Observation, in two halves.

1. ``read_frame`` (libsumo): a raw snapshot of every vehicle and person and every signal.
2. ``build_observation`` (pure): the last few RawFrames + the RoadMap + a route → the Observation
   of *any* vehicle. The closed loop and the recorded demonstrations both go through it, so
   a planner sees identical inputs online and offline.

Conventions: SUMO reports the front-bumper centre and navigational degrees; RawFrame stores box
centres and theta in radians CCW from +x. The ego pose in the Observation is its rear axle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import itemgetter

import numpy as np

from sncosim.geometry import project_to_polyline
from sncosim.roadmap import RoadMap
from sncosim.types import (
    AgentKind,
    AgentTrack,
    Crosswalk,
    EgoState,
    JunctionFoe,
    LinkAhead,
    Observation,
    Route,
    VehicleParams,
)

# m: agents nearer than this are observed. A 4 s plan meets oncoming traffic up to (v_ego + v_foe) x 4 s
# away (110 m at 50 km/h each), and a permissive left at 50 km/h must see the oncoming lanes about
# 105 m out (AASHTO's intersection sight distance): at 60 m the priority foe of a 'g' link appeared
# only once the ego was inside the junction, and the fallback stopped it there (grid, s19).
AGENT_RADIUS_M = 120.0
MAP_RADIUS_M = 60.0  # m: lanes and crosswalks nearer than this are observed
HISTORY_STEPS = 10  # frames of history (1 s at 0.1 s)
LINK_LOOKAHEAD_M = 150.0  # upcoming connections reported this far ahead
JUNCTION_FOE_RANGE_M = 60.0

_VCLASS_KIND = {
    "passenger": AgentKind.CAR, "private": AgentKind.CAR, "taxi": AgentKind.CAR, "evehicle": AgentKind.CAR,
    "emergency": AgentKind.CAR, "authority": AgentKind.CAR, "army": AgentKind.CAR, "vip": AgentKind.CAR,
    "bus": AgentKind.BUS, "coach": AgentKind.BUS, "tram": AgentKind.BUS,
    "truck": AgentKind.TRUCK, "trailer": AgentKind.TRUCK, "delivery": AgentKind.TRUCK,
    "bicycle": AgentKind.CYCLIST, "motorcycle": AgentKind.MOTORCYCLE, "moped": AgentKind.MOTORCYCLE,
    "pedestrian": AgentKind.PEDESTRIAN,
}


def kind_of_vclass(vclass: str) -> AgentKind:
    return _VCLASS_KIND.get(vclass, AgentKind.CAR)


@dataclass(frozen=True)
class RawFrame:
    """Everything SUMO knows at one instant, as columns (one entry per vehicle / person).

    Poses are box centres (m), theta in radians; ``lane_pos`` is the front bumper's position
    along ``lane`` (m); ``waiting_s`` is SUMO's waiting time (s at < 0.1 m/s).
    """

    time: float
    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    a: np.ndarray
    length: np.ndarray
    width: np.ndarray
    lanes: tuple[str, ...]
    lane_pos: np.ndarray
    waiting_s: np.ndarray
    tls_states: dict[str, str]
    junction_foes: dict[str, tuple[JunctionFoe, ...]] = field(default_factory=dict)

    def index(self, vehicle_id: str) -> int:
        """Row of ``vehicle_id`` (raises KeyError when absent)."""
        i = self.row_of(vehicle_id)
        if i < 0:
            raise KeyError(vehicle_id)
        return i

    def row_of(self, vehicle_id: str) -> int:
        """Row of ``vehicle_id``, or -1 when absent (cached lookup)."""
        return self.index_map.get(vehicle_id, -1)

    @property
    def index_map(self) -> dict[str, int]:
        """id -> row (cached)."""
        try:
            return self._index
        except AttributeError:
            object.__setattr__(self, "_index", {v: i for i, v in enumerate(self.ids)})
            return self._index

    @property
    def states4(self) -> np.ndarray:
        """(N, 4) x, y, theta, v per row (cached)."""
        try:
            return self._states4
        except AttributeError:
            object.__setattr__(self, "_states4", np.column_stack([self.x, self.y, self.theta, self.v]))
            return self._states4


# Vehicles whose kind or size changed while in the simulation (vehicle.setType: the turning-truck
# adversary makes a queued car a 12 m bus) -> how often; a FrameReader re-reads a vehicle's static data
# when this count differs from the one it cached it with (s27: the bus was observed, traced and scored
# as the 5 m car it had been, 7 m short).
_RESIZED: dict[str, int] = {}


def vehicle_resized(vid: str) -> None:
    """Call after changing ``vid``'s type, length, width or class: every FrameReader reads them again."""
    _RESIZED[vid] = _RESIZED.get(vid, 0) + 1


class FrameReader:
    """Reads RawFrames from the running libsumo simulation (caches per-vehicle static data)."""

    def __init__(self) -> None:
        # id -> (kind, length, width, vehicle_resized count when read)
        self._static: dict[str, tuple[str, float, float, int]] = {}
        self._tls_ids: tuple[str, ...] | None = None
        self._subscribed: tuple[str, float] | None = None

    def _context(self, around: str, radius: float) -> dict[str, tuple]:
        """Vehicles within ``radius`` + 10 m of ``around`` through a libsumo context subscription
        (results of the last step; the first call subscribes and reads with getters)."""
        import libsumo as ls

        key = (around, radius)
        if self._subscribed != key:
            ls.vehicle.subscribeContext(around, ls.CMD_GET_VEHICLE_VARIABLE, radius + 10.0, list(_CONTEXT_VARS))
            self._subscribed = key
            return {vid: _vehicle_values(ls.vehicle, vid) for vid in ls.vehicle.getIDList()}
        res = ls.vehicle.getContextSubscriptionResults(around)
        return {vid: tuple(r[k] for k in _CONTEXT_VARS) for vid, r in res.items()}

    def read(self, foes_for: tuple[str, ...] = (), around: str = "", radius: float = AGENT_RADIUS_M) -> RawFrame:
        """Snapshot of all vehicles and persons, or (``around`` = a vehicle id) only of those
        whose front bumper is within ``radius`` m of that vehicle's (the closed loop's case:
        far traffic costs one getPosition call each, not seven getters)."""
        import libsumo as ls

        veh = ls.vehicle
        per = ls.person
        per_ids = list(per.getIDList())
        values: dict[str, tuple] = {}
        if around and around in veh.getIDList():
            # one C++-side spatial query per step instead of seven getters per vehicle
            values = self._context(around, radius)
            if around not in values:
                values[around] = _vehicle_values(veh, around)
            ids = list(values)
            cx, cy = values[around][0]
            r2 = (radius + 10.0) ** 2  # + margin: box centres vs bumpers
            per_ids = [p for p in per_ids if _near(per.getPosition(p), cx, cy, r2)]
        else:
            ids = list(veh.getIDList())
            values = {vid: _vehicle_values(veh, vid) for vid in ids}
        n_v = len(ids)
        all_ids = ids + per_ids
        n = len(all_ids)
        x = np.empty(n)
        y = np.empty(n)
        th = np.empty(n)
        v = np.empty(n)
        a = np.zeros(n)
        ln = np.empty(n)
        wd = np.empty(n)
        lp = np.empty(n)
        wt = np.empty(n)
        lanes = []
        kinds = []
        static = self._static
        resized = _RESIZED
        for i, vid in enumerate(ids):
            st = static.get(vid)
            if st is None or (resized and st[3] != resized.get(vid, 0)):
                st = (kind_of_vclass(veh.getVehicleClass(vid)).value, veh.getLength(vid), veh.getWidth(vid),
                      resized.get(vid, 0))
                static[vid] = st
            kinds.append(st[0])
            ln[i] = st[1]
            wd[i] = st[2]
            (px, py), angle, v[i], a[i], lane, lp[i], wt[i] = values[vid]
            t = math.radians(90.0 - angle)
            half = st[1] / 2.0
            x[i] = px - half * math.cos(t)
            y[i] = py - half * math.sin(t)
            th[i] = t
            lanes.append(lane)
        for j, pid in enumerate(per_ids):
            i = n_v + j
            st = static.get(pid)
            if st is None:
                st = (AgentKind.PEDESTRIAN.value, per.getLength(pid), per.getWidth(pid), 0)
                static[pid] = st
            kinds.append(st[0])
            ln[i] = st[1]
            wd[i] = st[2]
            px, py = per.getPosition(pid)
            t = math.radians(90.0 - per.getAngle(pid))
            x[i] = px - st[1] / 2.0 * math.cos(t)
            y[i] = py - st[1] / 2.0 * math.sin(t)
            th[i] = t
            v[i] = per.getSpeed(pid)
            lanes.append(per.getLaneID(pid))
            lp[i] = per.getLanePosition(pid)
            wt[i] = per.getWaitingTime(pid)
        if self._tls_ids is None:
            self._tls_ids = tuple(ls.trafficlight.getIDList())
        tls = {t: ls.trafficlight.getRedYellowGreenState(t) for t in self._tls_ids}
        foes = {}
        for vid in foes_for:
            if vid in static and vid in ids:
                foes[vid] = tuple(
                    JunctionFoe(
                        foe_id=f[0], ego_distance=f[1], foe_distance=f[2], ego_exit_distance=f[3],
                        foe_exit_distance=f[4], ego_must_yield=bool(f[7]),
                    )
                    for f in veh.getJunctionFoes(vid, JUNCTION_FOE_RANGE_M)
                )
        return RawFrame(
            time=float(ls.simulation.getTime()), ids=tuple(all_ids), kinds=tuple(kinds), x=x, y=y, theta=th, v=v,
            a=a, length=ln, width=wd, lanes=tuple(lanes), lane_pos=lp, waiting_s=wt, tls_states=tls,
            junction_foes=foes,
        )


# libsumo's variable ids (VAR_POSITION, VAR_ANGLE, VAR_SPEED, VAR_ACCELERATION, VAR_LANE_ID, VAR_LANEPOSITION,
# VAR_WAITING_TIME; a test checks them against libsumo)
_CONTEXT_VARS = (0x42, 0x43, 0x40, 0x72, 0x51, 0x56, 0x7A)


def _vehicle_values(veh, vid: str) -> tuple:
    """The same seven values as _CONTEXT_VARS, through plain getters."""
    return (veh.getPosition(vid), veh.getAngle(vid), veh.getSpeed(vid), veh.getAcceleration(vid), veh.getLaneID(vid),
            veh.getLanePosition(vid), veh.getWaitingTime(vid))


def _near(pos: tuple[float, float], cx: float, cy: float, r2: float) -> bool:
    return (pos[0] - cx) ** 2 + (pos[1] - cy) ** 2 <= r2


# ---------------------------------------------------------------- pure part


def rear_axle_state(frame: RawFrame, i: int, vehicle: VehicleParams) -> tuple[float, float, float]:
    """Rear-axle (x, y, theta) of row ``i``: the box centre moved back by the centre offset."""
    off = vehicle.center_from_rear_axle
    t = frame.theta[i]
    return frame.x[i] - off * math.cos(t), frame.y[i] - off * math.sin(t), t


def _history(frames: list[RawFrame], vid: str) -> np.ndarray:
    """(H, 5) time, x, y, theta, v (box centre) of ``vid`` over the frame window, oldest first."""
    rows = []
    for f in frames[-HISTORY_STEPS - 1 :]:
        i = f.row_of(vid)
        if i >= 0:
            rows.append((f.time, *f.states4[i].tolist()))
    return np.asarray(rows, dtype=float).reshape(-1, 5)


_KINDS = {k.value: k for k in AgentKind}


def _histories(frames: list[RawFrame], ids: list[str]) -> list[np.ndarray]:
    """(H_j, 4) histories x, y, theta, v (oldest first) of ``ids`` over the frame window, gathered
    with one vectorised lookup per frame."""
    window = frames[-HISTORY_STEPS - 1 :]
    n = len(ids)
    if n == 0:
        return []
    stack = np.full((len(window), n, 4), np.nan)
    complete = True
    get_rows = itemgetter(*ids)  # one C call per frame while every id is in it
    for t, f in enumerate(window):
        index = f.index_map
        try:
            stack[t] = f.states4[np.array(get_rows(index), ndmin=1)]
        except KeyError:
            complete = False
            rows = np.array([index.get(a, -1) for a in ids])
            ok = rows >= 0
            stack[t, ok] = f.states4[rows[ok]]
    if complete:
        return list(stack.transpose(1, 0, 2))
    valid = ~np.isnan(stack[:, :, 0])
    return [stack[valid[:, j], j] for j in range(n)]


def _agent_track(**values) -> AgentTrack:
    """AgentTrack(**values) without the frozen dataclass's per-field ``object.__setattr__`` (a
    third of build_observation's time with 30 agents); every field must be given (the same object:
    AgentTrack has no __post_init__ and no slots)."""
    obj = object.__new__(AgentTrack)
    obj.__dict__.update(values)
    return obj


def observed_ego_state(frames: list[RawFrame], vehicle_id: str, vehicle: VehicleParams) -> EgoState:
    """The state of ``vehicle_id`` at the last frame as SUMO moved it (rear axle); jerk and
    curvature by finite differences against the frame before. Raises KeyError if absent."""
    cur = frames[-1]
    i = cur.index(vehicle_id)
    ex, ey, eth = rear_axle_state(cur, i, vehicle)
    jerk = 0.0
    kappa = 0.0
    if len(frames) >= 2:
        try:
            p = frames[-2]
            k = p.index(vehicle_id)
            dt = max(cur.time - p.time, 1e-6)
            jerk = (cur.a[i] - p.a[k]) / dt
            ds = cur.v[i] * dt
            kappa = float(np.arctan2(np.sin(eth - p.theta[k]), np.cos(eth - p.theta[k])) / ds) if ds > 1e-3 else 0.0
        except KeyError:
            pass
    return EgoState(time=cur.time, x=ex, y=ey, theta=eth, v=float(cur.v[i]), a=float(cur.a[i]), kappa=kappa, jerk=jerk)


class FrameWindow:
    """The last HISTORY_STEPS + 1 frames read around one vehicle of the running simulation: what
    its Observation is built from (reads through a FrameReader)."""

    def __init__(self, vehicle_id: str, radius: float) -> None:
        self.vehicle_id = vehicle_id
        self.radius = radius  # m around the vehicle that each frame covers
        self.frames: list[RawFrame] = []
        self._reader = FrameReader()

    def read(self, with_foes: bool = True) -> RawFrame:
        """Read the current frame (with the vehicle's junction foes unless ``with_foes`` is False)."""
        frame = self._reader.read(
            foes_for=(self.vehicle_id,) if with_foes else (), around=self.vehicle_id, radius=self.radius
        )
        self.frames.append(frame)
        del self.frames[: -HISTORY_STEPS - 1]
        return frame

    @property
    def latest(self) -> RawFrame:
        return self.frames[-1]


def build_observation(
    frames: list[RawFrame],
    roadmap: RoadMap,
    vehicle_id: str,
    route: Route,
    vehicle: VehicleParams,
    radius: float = AGENT_RADIUS_M,
    ego_state: EgoState | None = None,
    map_radius: float = MAP_RADIUS_M,
) -> Observation:
    """The Observation of ``vehicle_id`` at the last frame (pure: frames + map + route).

    ``radius`` (m): agents observed (box centres); ``map_radius`` (m): lanes and crosswalks observed.
    ``vehicle`` supplies the ego's geometry (rear-axle offset). ``ego_state``, when given,
    replaces the ego's kinematics read from the frame: a harness-moved ego knows its own state
    exactly (its localisation), whereas SUMO re-derives speed from the moved positions.
    Raises KeyError if the vehicle is not in the last frame.
    """
    cur = frames[-1]
    i = cur.index(vehicle_id)
    ego = ego_state if ego_state is not None else observed_ego_state(frames, vehicle_id, vehicle)
    ex, ey = ego.x, ego.y
    hist = _history(frames, vehicle_id)
    off = vehicle.center_from_rear_axle
    hist[:, 1] -= off * np.cos(hist[:, 3])
    hist[:, 2] -= off * np.sin(hist[:, 3])

    # agents in range (box centres), with history
    d2 = (cur.x - cur.x[i]) ** 2 + (cur.y - cur.y[i]) ** 2
    near = np.nonzero(d2 < radius * radius)[0]
    near = near[np.argsort(d2[near], kind="stable")]
    near = near[near != i]
    histories = _histories(frames, [cur.ids[k] for k in near])
    cols = [c[near].tolist() for c in (cur.x, cur.y, cur.theta, cur.v, cur.a, cur.length, cur.width, cur.waiting_s)]
    agents = [
        _agent_track(
            id=cur.ids[k], kind=_KINDS[cur.kinds[k]], x=ax, y=ay, theta=ath, v=av, a=aa, length=al, width=aw,
            lane_id=cur.lanes[k], history=h, stopped_for_s=wait,
        )
        for k, h, ax, ay, ath, av, aa, al, aw, wait in zip(near.tolist(), histories, *cols)
    ]
    lanes = [roadmap.lanes[lid] for lid in roadmap.lanes_near(ex, ey, map_radius)]
    ped_on = {}
    for k in near:
        if cur.kinds[k] == AgentKind.PEDESTRIAN.value and cur.lanes[k] in roadmap.crosswalks:
            ped_on.setdefault(cur.lanes[k], []).append(cur.ids[k])
    crosswalks = []
    for cid, poly in roadmap.crosswalks.items():
        c = poly[0]
        if (c[0] - ex) ** 2 + (c[1] - ey) ** 2 < map_radius * map_radius:
            crosswalks.append(Crosswalk(id=cid, polygon=poly, pedestrians=tuple(ped_on.get(cid, ()))))
    ego_lane = cur.lanes[i]
    links = links_along_route(roadmap, route, ego_lane, float(cur.lane_pos[i]), cur.tls_states)
    progress = float(project_to_polyline(np.array([[ex, ey]]), route.centerline, route.arclength)[0][0])
    speed_limit = roadmap.lanes[ego_lane].speed_limit if ego_lane in roadmap.lanes else 13.89
    foes = cur.junction_foes.get(vehicle_id, ())
    if foes:
        links = tuple(
            LinkAhead(**{**lk.__dict__, "foes": tuple(f.foe_id for f in foes if f.ego_must_yield)}) if n == 0 else lk
            for n, lk in enumerate(links)
        )
    return Observation(
        time=cur.time, ego=ego, ego_history=hist, agents=tuple(agents), lanes=tuple(lanes),
        crosswalks=tuple(crosswalks), links_ahead=links, junction_foes=foes, route=route, route_progress=progress,
        ego_lane_id=ego_lane, speed_limit=speed_limit, vehicle=vehicle, tls_states=dict(cur.tls_states),
    )


def links_along_route(
    roadmap: RoadMap, route: Route, lane_id: str, lane_pos: float, tls_states: dict[str, str]
) -> tuple[LinkAhead, ...]:
    """Connections on the route ahead of a vehicle on ``lane_id`` at ``lane_pos`` (front bumper, m),
    with their live state (signal letter from ``tls_states`` or the static junction letter)."""
    seq = route.lane_ids
    if lane_id not in roadmap.lanes:
        return ()
    here = roadmap.lanes[lane_id]
    # index in the route's lane sequence: the lane itself, or the last route lane on the same edge
    start = None
    for n in range(len(seq) - 1, -1, -1):
        if seq[n] == lane_id:
            start = n
            break
    if start is None:
        for n in range(len(seq) - 1, -1, -1):
            if roadmap.lanes[seq[n]].edge_id == here.edge_id:
                start = n
                break
    if start is None:
        return ()
    out = []
    dist = roadmap.lanes[seq[start]].length - lane_pos
    n = start
    while n < len(seq) - 1 and dist < LINK_LOOKAHEAD_M:
        a, b = seq[n], seq[n + 1]
        la, lb = roadmap.lanes[a], roadmap.lanes[b]
        if la.edge_id == lb.edge_id:  # lane change inside the edge: no connection
            n += 1
            continue
        if not la.is_internal:
            conn = next((c for c in roadmap.connections.get(a, ()) if (c.via or c.to_lane) == b), None)
            if conn is not None:
                if conn.tls_id and conn.tls_id in tls_states and 0 <= conn.link_index < len(tls_states[conn.tls_id]):
                    state = tls_states[conn.tls_id][conn.link_index]
                else:
                    state = conn.state
                out.append(
                    LinkAhead(
                        from_lane=a, to_lane=conn.to_lane, via_lane=conn.via, state=state, distance=float(dist),
                        has_priority=state in "GMO", tls_id=conn.tls_id, stop_line=roadmap.stop_lines[a],
                        junction_id=roadmap.edge_to_node.get(la.edge_id, ""),
                    )
                )
        dist += lb.length
        n += 1
    return tuple(out)


__all__ = [
    "FrameReader", "FrameWindow", "RawFrame", "build_observation", "links_along_route",
    "observed_ego_state", "rear_axle_state",
]
