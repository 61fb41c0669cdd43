"""Agent motion prediction for the collision checks, behind one interface.

A predictor maps the observed agents to ``AgentForecast``: box-centre poses (M, T+1) of M modes
(each mode belongs to one agent; lane following gives one mode per branch at junctions).

- ``ConstantVelocityTurnRate``: constant speed and yaw rate (yaw rate from the last 0.4 s of
  heading history), closed-form arcs.
- ``LaneFollowing``: constant speed along the RoadMap lane graph from the agent's lane, one mode
  per successor path (branching at junctions), the box placed as SUMO places it (front and back
  bumper on the path, the box along the chord between them: ``lane_box_poses``, s28), its offset
  now from that pose fading out over 2 s; agents off the lane graph (pedestrians, unknown lanes)
  fall back to CTRV.
- ``JunctionLanes`` (the default, 'ctrv_junction'): CTRV, except that a vehicle already on a
  junction-internal lane follows that lane (it is committed to its connection). CTRV drives a
  turning vehicle on along its current yaw rate: an oncoming car turning inside the junction was
  swept across the ego's approach lane 40 m away, 2.5 s ahead, and the layer braked the ego for one
  step at a time (idm+fallback's jerk below -5 m/s^3 at the intersection, s19). A vehicle on a
  normal lane keeps CTRV's path only within its own edge (s25, ``bound_to_edge``): SUMO never moves
  a vehicle sideways off its edge between junctions, but CTRV carried an oncoming car's lane change
  into its leftmost lane on across the centre line into the ego's lane 3 s ahead, and the layer
  slowed the ego from 8 to 4 m/s behind a turn it had already made (ml+fallback passiveness,
  arterial J3, held-out evaluation: 4 of 8 scenes). A vehicle heading back towards its own lane's
  centre line (SUMO's sublane alignment) is kept between its offset and that line (s26): CTRV's yaw
  rate turned a truck's 0.2 m drift back to its centre into a cut-in 1.1 m into the ego's lane.
  Lane positions are measured on the lane extended beyond its ends (a box centre still behind the
  start of the junction lane its front is on was 1.4 m "off" it and predicted sideways into the ego).
  A lane-followed vehicle heading off every path of its lane is changing lanes (SUMO goes on with a
  lane change inside the junction): it is also forecast along the neighbouring lane it heads for (s30).

Speed along the predicted path: constant, except for a vehicle braking harder than
BRAKING_PREDICT_MPS2, which keeps its deceleration until it stops (s20), and one inside a junction
accelerating harder than ACCEL_PREDICT_MPS2, which keeps its acceleration for ACCEL_PREDICT_S (s26).
With constant speed a leader braking at 7.2 m/s^2 was predicted to drive on: a comfortable stop looked
collision-free, replaced the base planner's hard braking, and hit it (idm+fallback, sudden-brake
leader, intersection).

``displacement_errors`` gives open-loop ADE/FDE (min over modes) against the actual future.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sncosim.geometry import interpolate_polyline, polyline_arclength, project_to_extended_polyline, wrap_angle
from sncosim.roadmap import RoadMap
from sncosim.types import AgentKind, AgentTrack, Lane

YAW_RATE_WINDOW = 5  # history rows (0.4 s at 0.1 s) used for the yaw rate
MAX_YAW_RATE = 1.0  # rad/s, clip (nuPlan comfort yaw rate is 0.95 rad/s)
LANE_PATH_LENGTH_M = 120.0  # m of lane-graph path beyond the agent's lane (25 m/s x 4 s + slack)
MAX_BRANCHES = 4  # modes per agent at most
BACK_PATH_LENGTH_M = 20.0  # m of single-predecessor lanes kept behind the agent's lane (a bus's back is on them)
LATERAL_FADE_S = 2.0  # s over which an agent's offset from its modelled pose on the lane fades to zero
MAX_LANE_OFFSET_M = 2.5  # an agent further than this (m) from its modelled pose on every path uses CTRV
STATIC_AFTER_S = 2.0  # Observation.static_obstacles threshold
# m/s^2: an agent decelerating harder than this is predicted to keep braking to a stop. Above SUMO's
# dawdling (Krauss sigma 0.5 x accel 2.6 = 1.3 m/s^2) and ordinary slowing; below its normal decel 4.5.
BRAKING_PREDICT_MPS2 = 3.0
# m/s^2 and s: a vehicle inside a junction (on an internal lane, committed to its connection)
# accelerating harder than this keeps its acceleration for ACCEL_PREDICT_S, then its speed (s26). At
# constant speed a left-turner pulling away at 2 m/s^2 from 0.8 m/s in the junction ahead stayed in the
# ego's path for 4 s, and the layer braked the ego from 12.7 m/s into discomfort braking (ml+fallback,
# grid B1). Above SUMO's dawdling (it only takes acceleration away). Not before the junction: a car
# accelerating out of a turn towards its red light was then predicted into the junction the ego was
# crossing on green (a first version, held-out grid 015: new discomfort braking).
ACCEL_PREDICT_MPS2 = 1.0
ACCEL_PREDICT_S = 1.5
# m: an agent further than this off its lane's centre line and heading back towards it is realigning
# (bound_to_edge); nearer, the offset is projection noise
REALIGN_MIN_OFFSET_M = 0.01
# rad: a lane-followed vehicle heading further than this off every path of its lane is changing lanes
# (LaneFollowing._lane_change_modes). Background traffic on junction lanes of two development scenes: p99 0.034 rad
# (grid, no lane change), its larger values SUMO's lane changes continued in the junction (arterial)
LANE_CHANGE_HEADING_RAD = 0.03
MIN_ACCEL_SPEED_MPS = 0.1  # m/s: tau is distance over speed, so a standing agent is not accelerated


@dataclass(frozen=True)
class AgentForecast:
    """Predicted boxes: poses (M, T+1) at ``dt``; ``agent_index`` (M,) into the observed agents."""

    agent_ids: tuple[str, ...]
    agent_index: np.ndarray  # (M,) int
    x: np.ndarray  # (M, T+1) box centre, m
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray  # (M, T+1) speed, m/s
    length: np.ndarray  # (M,)
    width: np.ndarray
    probability: np.ndarray  # (M,), sums to 1 per agent
    static: np.ndarray  # (M,) bool: stopped vehicles (obs.static_obstacles)
    pedestrian: np.ndarray  # (M,) bool
    dt: float

    @property
    def steps(self) -> int:
        return self.x.shape[1] - 1 if self.x.ndim == 2 else 0

    @staticmethod
    def empty(steps: int, dt: float) -> AgentForecast:
        z = np.zeros((0, steps + 1))
        e = np.zeros(0)
        return AgentForecast((), np.zeros(0, dtype=int), z, z, z, z, e, e, e, np.zeros(0, bool), np.zeros(0, bool), dt)


class Predictor(Protocol):
    """Predicts every agent ``steps`` steps of ``dt`` seconds ahead."""

    name: str

    def predict(self, agents: tuple[AgentTrack, ...], steps: int, dt: float) -> AgentForecast: ...


def _yaw_rates(agents: tuple[AgentTrack, ...], dt: float) -> np.ndarray:
    """Yaw rate (rad/s) of each agent over its last YAW_RATE_WINDOW history rows (0 for pedestrians
    and agents with fewer than 2 rows), clipped to MAX_YAW_RATE; one array pass over all agents."""
    w = np.zeros(len(agents))
    rows = [(i, h[-1, 2], h[-min(len(h), YAW_RATE_WINDOW), 2], min(len(h), YAW_RATE_WINDOW))
            for i, ag in enumerate(agents)
            if ag.kind != AgentKind.PEDESTRIAN and (h := ag.history) is not None and len(h) >= 2]
    if rows:
        idx, last, first, k = (np.array(c) for c in zip(*rows))
        w[idx] = wrap_angle(last - first) / ((k - 1) * dt)
    return np.clip(w, -MAX_YAW_RATE, MAX_YAW_RATE)


def speed_profile(v: np.ndarray, a: np.ndarray, t: np.ndarray, may_accelerate: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(tau s, speed m/s), each (A, T), of (A,) agents at speeds ``v`` (m/s) over times ``t`` (T,):
    an agent covers v tau by time t. tau = t (constant speed), except for agents with ``a`` below
    -BRAKING_PREDICT_MPS2, which brake at ``a`` to rest (tau = (v t_b - a t_b^2 / 2) / v, t_b = min(t, t_stop)),
    and moving agents of ``may_accelerate`` (A,) bool (default none) with ``a`` above ACCEL_PREDICT_MPS2,
    which accelerate at ``a`` for t_a = min(t, ACCEL_PREDICT_S) and then hold their speed
    (tau = t + a t_a (t - t_a / 2) / v)."""
    v = np.asarray(v, float)
    a = np.asarray(a, float)
    tt = np.asarray(t, float)[None]
    tau = np.broadcast_to(tt, (len(v), len(t))).copy()
    speed = np.repeat(v[:, None], len(t), axis=1)
    braking = (a < -BRAKING_PREDICT_MPS2) & (v > 0.0)
    if braking.any():
        b, vb = -a[braking][:, None], v[braking][:, None]
        tb = np.minimum(tt, vb / b)
        tau[braking] = tb - 0.5 * b * tb * tb / vb
        speed[braking] = np.maximum(vb - b * tt, 0.0)
    rising = np.zeros(len(v), bool) if may_accelerate is None else np.asarray(may_accelerate, bool)
    rising &= (a > ACCEL_PREDICT_MPS2) & (v > MIN_ACCEL_SPEED_MPS)
    if rising.any():
        g, vg = a[rising][:, None], v[rising][:, None]
        ta = np.minimum(tt, ACCEL_PREDICT_S)
        tau[rising] = tt + g * ta * (tt - 0.5 * ta) / vg
        speed[rising] = vg + g * ta
    return tau, speed


def _ctrv(x0, y0, th0, v, w, t):
    """Constant speed / yaw rate poses for (A,) initial states at times ``t`` (T,) or per agent
    (A, T) (speed_profile's tau) -> (A, T) each."""
    tt = t if np.ndim(t) == 2 else t[None]
    th = th0[:, None] + w[:, None] * tt
    straight = np.abs(w) < 1e-3
    ws = np.where(straight, 1.0, w)[:, None]
    xs = np.where(straight[:, None], x0[:, None] + v[:, None] * t * np.cos(th0)[:, None],
                  x0[:, None] + v[:, None] / ws * (np.sin(th) - np.sin(th0)[:, None]))
    ys = np.where(straight[:, None], y0[:, None] + v[:, None] * t * np.sin(th0)[:, None],
                  y0[:, None] - v[:, None] / ws * (np.cos(th) - np.cos(th0)[:, None]))
    return xs, ys, th


def _agent_arrays(agents):
    return (np.array([a.x for a in agents], float), np.array([a.y for a in agents], float),
            np.array([a.theta for a in agents], float), np.array([max(a.v, 0.0) for a in agents], float))


def _meta(agents):
    static = np.array([a.stopped_for_s >= STATIC_AFTER_S and a.kind != AgentKind.PEDESTRIAN for a in agents], bool)
    ped = np.array([a.kind == AgentKind.PEDESTRIAN for a in agents], bool)
    return static, ped


class ConstantVelocityTurnRate:
    """Constant speed and yaw rate (CTRV); stopped vehicles stay put."""

    name = "ctrv"

    def predict(self, agents: tuple[AgentTrack, ...], steps: int, dt: float) -> AgentForecast:
        if not agents:
            return AgentForecast.empty(steps, dt)
        t = dt * np.arange(steps + 1)
        x0, y0, th0, v = _agent_arrays(agents)
        static, ped = _meta(agents)
        v = np.where(static, 0.0, v)
        tau, speed = speed_profile(v, np.array([a.a for a in agents], float), t)
        xs, ys, th = _ctrv(x0, y0, th0, v, _yaw_rates(agents, dt), tau)
        n = len(agents)
        return AgentForecast(
            agent_ids=tuple(a.id for a in agents), agent_index=np.arange(n), x=xs, y=ys, theta=th,
            v=speed, length=np.array([a.length for a in agents], float),
            width=np.array([a.width for a in agents], float), probability=np.ones(n), static=static,
            pedestrian=ped, dt=dt,
        )


class LaneFollowing:
    """Constant speed along the lane graph of a RoadMap, one mode per branch (at most MAX_BRANCHES)."""

    name = "lane"
    internal_only = False  # JunctionLanes: only agents on junction-internal lanes follow the lane graph

    def __init__(self, roadmap: RoadMap) -> None:
        self.roadmap = roadmap
        self._paths: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._predecessors: dict[str, list[str]] | None = None
        self._fallback = ConstantVelocityTurnRate()

    def lane_paths(self, lane_id: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """Polylines (K, 2) along ``lane_id``'s successors, each led in by the lanes behind it
        (``_lanes_behind``), with arc lengths (K,) from the start of ``lane_id`` (negative behind it)."""
        if lane_id in self._paths:
            return self._paths[lane_id]
        lanes, succ = self.roadmap.lanes, self.roadmap.successors
        done: list[list[str]] = []
        frontier = [([lane_id], lanes[lane_id].length)]
        while frontier:
            seq, length = frontier.pop(0)
            nxt = [n for n in succ.get(seq[-1], ()) if n in lanes and lanes[n].allows_car]
            crowded = len(done) + len(frontier) + len(nxt) > 4 * MAX_BRANCHES
            if length - lanes[lane_id].length >= LANE_PATH_LENGTH_M or not nxt or crowded:
                done.append(seq)
                continue
            for n in nxt:
                frontier.append((seq + [n], length + lanes[n].length))
        behind = self._lanes_behind(lane_id)
        paths = []
        start = sum(len(lanes[lid].centerline) for lid in behind)  # index of lane_id's first point
        for seq in done[:MAX_BRANCHES]:
            pts = np.concatenate([lanes[lid].centerline for lid in behind + seq])
            keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-3])
            arc = polyline_arclength(pts[keep])
            if len(arc) >= 2:
                # arc length 0 stays at the start of lane_id's centre line (negative behind it), measured
                # on the geometry: a lane's stated length may differ from its centre line's
                first = np.count_nonzero(keep[: start + 1]) - 1
                paths.append((pts[keep], arc - arc[first]))
        self._paths[lane_id] = paths
        return paths

    def _lanes_behind(self, lane_id: str) -> list[str]:
        """The lanes (oldest first) that lead into ``lane_id`` alone, up to BACK_PATH_LENGTH_M: a long
        vehicle's back bumper is still on them while its front turns (lane_box_poses). Stops where a
        lane has no single car predecessor."""
        if self._predecessors is None:
            pred: dict[str, list[str]] = {}
            for a, nexts in self.roadmap.successors.items():
                for b in nexts:
                    pred.setdefault(b, []).append(a)
            self._predecessors = pred
        lanes, chain, length, lane = self.roadmap.lanes, [], 0.0, lane_id
        while length < BACK_PATH_LENGTH_M:
            before = [p for p in self._predecessors.get(lane, ()) if p in lanes]
            if len(before) != 1 or not lanes[before[0]].allows_car or before[0] in chain or before[0] == lane_id:
                break
            lane = before[0]
            chain.insert(0, lane)
            length += lanes[lane].length
        return chain

    def _lane_change_modes(self, ag: AgentTrack, lane: Lane, modes: list[tuple], s: np.ndarray, fade: np.ndarray
                           ) -> list[tuple]:
        """A vehicle heading more than LANE_CHANGE_HEADING_RAD off every path of its lane (``modes``) is
        changing lanes towards the side it heads to (SUMO's continuous lane change goes on inside a
        junction): the paths of that neighbouring lane of its edge (its offset from them fading out like
        any other, ``s`` (T+1,) m its arc lengths along its own lane). s30, stress intersection (development
        seed 2): a car cutting in from the left lane entered its junction lane, which shifts 3.2 m left,
        while SUMO went on sliding it right into the ego's connection. Followed along its own lane it was
        forecast to pull away, the layer kept the base plan, and the ego ran into its side 1.3 s later."""
        dth = [float(wrap_angle(ag.theta - heading[0])) for _, _, heading, _ in modes]
        turn = min(dth, key=abs)
        siblings = self.roadmap.edge_lanes.get(lane.edge_id, ())
        k = lane.index + (1 if turn > 0 else -1)  # index 0 is the rightmost lane
        if abs(turn) <= LANE_CHANGE_HEADING_RAD or not 0 <= k < len(siblings):
            return []
        target = self.roadmap.lanes.get(siblings[k])
        if target is None or not target.allows_car:
            return []
        s_target, _, _ = project_to_extended_polyline(np.array([[ag.x, ag.y]]), target.centerline)
        out = []
        for pts, arc in self.lane_paths(target.id):
            px, py, heading = lane_box_poses(pts, arc, s_target[0] + (s - s[0]), ag.length)
            rx, ry = ag.x - px[0], ag.y - py[0]
            out.append((px + rx * fade, py + ry * fade, heading, float(np.hypot(rx, ry))))
        return out

    def predict(self, agents: tuple[AgentTrack, ...], steps: int, dt: float) -> AgentForecast:
        """CTRV rows, with the modes along the lane graph in place of the row of each vehicle that follows it."""
        if not agents:
            return AgentForecast.empty(steps, dt)
        base = self._fallback.predict(agents, steps, dt)
        t = dt * np.arange(steps + 1)
        lanes = self.roadmap.lanes
        follow = []  # (agent index, its lane, the lane's paths) of the vehicles that follow the lane graph
        for i, ag in enumerate(agents):
            lane = lanes.get(ag.lane_id)
            if (lane is None or not lane.allows_car or (self.internal_only and not lane.is_internal)
                    or ag.kind == AgentKind.PEDESTRIAN or base.static[i]):
                continue
            paths = self.lane_paths(ag.lane_id)
            if paths:
                follow.append((i, lane, paths))
        if not follow:
            return base
        # speed profiles of the followers only (each row is its agent's own: the same floats as over all)
        who = np.array([i for i, _, _ in follow])
        tau, speed = speed_profile(np.array([max(agents[i].v, 0.0) for i in who]), np.array([agents[i].a for i in who]),
                                   t, may_accelerate=np.array([lane.is_internal for _, lane, _ in follow], bool))
        fade = np.clip(1.0 - t / LATERAL_FADE_S, 0.0, 1.0)
        modes_of: dict[int, list[tuple]] = {}  # agent index -> its lane modes (x, y, heading) and speed row
        for k, (i, lane, paths) in enumerate(follow):
            ag = agents[i]
            # extended: a box centre still behind the start of the junction lane its front is on
            s0, _, _ = project_to_extended_polyline(np.array([[ag.x, ag.y]]), lane.centerline)
            s = s0[0] + max(ag.v, 0.0) * tau[k]
            modes = []
            for pts, arc in paths:
                px, py, heading = lane_box_poses(pts, arc, s, ag.length)
                rx, ry = ag.x - px[0], ag.y - py[0]  # the box now, off its modelled pose (m)
                modes.append((px + rx * fade, py + ry * fade, heading, float(np.hypot(rx, ry))))
            if min(m[3] for m in modes) > MAX_LANE_OFFSET_M:
                continue
            modes += self._lane_change_modes(ag, lane, modes, s, fade)
            modes_of[i] = [(m[0], m[1], m[2], speed[k]) for m in modes]
        if not modes_of:
            return base
        counts = np.array([len(modes_of.get(i, ())) or 1 for i in range(len(agents))])  # rows per agent
        idx = np.repeat(np.arange(len(agents)), counts)
        first = np.cumsum(counts) - counts  # each agent's first row
        x, y, theta, v = base.x[idx], base.y[idx], base.theta[idx], base.v[idx]  # every row CTRV's, then the lane rows
        probability = np.ones(len(idx))
        for i, modes in modes_of.items():
            for row, (px, py, heading, sp) in enumerate(modes, start=int(first[i])):
                x[row], y[row], theta[row], v[row] = px, py, heading, sp
                probability[row] = 1.0 / len(modes)
        return AgentForecast(
            agent_ids=tuple(agents[i].id for i in idx), agent_index=idx, x=x, y=y, theta=theta, v=v,
            length=base.length[idx], width=base.width[idx], probability=probability, static=base.static[idx],
            pedestrian=base.pedestrian[idx], dt=dt,
        )


def lane_box_poses(pts: np.ndarray, arc: np.ndarray, s: np.ndarray, length: float):
    """Box centres and headings (x, y, theta), each (T+1,), of a vehicle ``length`` (m) long whose box
    centre is at arc lengths ``s`` (m) along the path ``pts`` (K, 2) with arc lengths ``arc``: as SUMO
    places it, front and back bumper on the path ``length`` apart along it (the path extended straight
    beyond its ends), the box along the chord between them. In a turn the chord cuts inside the path by
    about length²/(8 r): 2.5 m for a 14 m bus on a 10 m turn, whose front then sweeps 2 m further in
    than a box tangent to the path at its centre (s28: a turning bus forecast to pass a stopped ego by
    that tangent box hit it, stress-arterial development scene)."""
    half = 0.5 * length
    ends, _ = interpolate_polyline(pts, arc, np.concatenate([s + half, s - half]))  # both bumpers in one pass
    front, back = ends[: len(s)], ends[len(s):]
    heading = np.unwrap(np.arctan2(front[:, 1] - back[:, 1], front[:, 0] - back[:, 0]))
    return 0.5 * (front[:, 0] + back[:, 0]), 0.5 * (front[:, 1] + back[:, 1]), heading


def edge_band(roadmap: RoadMap, lane_id: str) -> tuple[float, float]:
    """(right, left) lateral offsets (m, + to the left) of the edges of the run of car lanes of
    ``lane_id``'s edge that holds it, from ``lane_id``'s centre line (a sidewalk or a lane closed
    to cars ends the run)."""
    lanes = roadmap.lanes
    lane = lanes[lane_id]
    ids = roadmap.edge_lanes.get(lane.edge_id, (lane_id,))
    by_index = {lanes[i].index: lanes[i] for i in ids if i in lanes}
    right = left = 0.5 * lane.width
    k = lane.index - 1
    while k in by_index and by_index[k].allows_car:
        right += by_index[k].width
        k -= 1
    k = lane.index + 1
    while k in by_index and by_index[k].allows_car:
        left += by_index[k].width
        k += 1
    return -right, left


def _edge_clamp(s, d, theta, lane_heading, lane_length, band_lo, band_hi, half_length, half_width):
    """The rule of ``bound_to_edge`` on lane-frame coordinates, rows of agents (A, T+1) and their (A, 1)
    lane data: (out, d clamped) with ``out`` (A, T+1) the poses to move."""
    rel = wrap_angle(theta - lane_heading)
    reach = half_width * np.abs(np.cos(rel)) + half_length * np.abs(np.sin(rel))
    d0 = d[:, :1]
    lo = np.minimum(band_lo + half_width, d0)
    hi = np.maximum(band_hi - half_width, d0)
    mid = 0.5 * (lo + hi)
    lo, hi = np.where(lo > hi, mid, lo), np.where(lo > hi, mid, hi)
    on_lane = s < lane_length - 1e-6
    out = on_lane & ((d - reach < band_lo) | (d + reach > band_hi))
    out &= (d < lo) | (d > hi) | (reach > half_width + 1e-9)
    # realigning: heading back towards its own centre line, the centre stops there
    realign = (np.abs(d0) > REALIGN_MIN_OFFSET_M) & (d0 * np.sin(rel[:, :1]) < 0.0)
    lo = np.where(realign, np.maximum(lo, np.minimum(d0, 0.0)), lo)
    hi = np.where(realign, np.minimum(hi, np.maximum(d0, 0.0)), hi)
    out |= on_lane & realign & ((d < lo - 1e-9) | (d > hi + 1e-9))
    out[:, 0] = False  # the agent's pose now
    return out, np.clip(d, lo, hi)


def bound_to_edge(x, y, theta, lane_line: np.ndarray, band: tuple[float, float], half_length: float,
                  half_width: float):
    """One agent's predicted box centres (T+1,) each kept on its edge: where the box (at its predicted
    heading) would reach past ``band`` (edge_band's offsets from ``lane_line``, the agent's lane), the
    centre moves back to half a width inside the band and the heading to the lane's. An agent heading
    back towards its lane's centre line (off it now, moving towards it) is kept between its offset now
    and the centre line: it is realigning, not changing lanes (s26). Poses beyond the lane's end (in
    the junction) and the pose now stay as they are; a band that does not hold the agent's centre now
    is widened to it. Returns (x, y, theta)."""
    arc = polyline_arclength(lane_line)
    s, d, k = project_to_extended_polyline(np.stack([x, y], axis=1), lane_line, arc)
    seg = np.diff(lane_line, axis=0)[k]
    seg_len = np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-9)
    ux, uy = seg[:, 0] / seg_len, seg[:, 1] / seg_len
    lane_heading = np.arctan2(uy, ux)
    out, dc = _edge_clamp(s[None], d[None], np.asarray(theta)[None], lane_heading[None], arc[-1],
                          band[0], band[1], half_length, half_width)
    out, dc = out[0], dc[0]
    if not out.any():
        return x, y, theta
    foot_x = lane_line[k, 0] + (s - arc[k]) * ux
    foot_y = lane_line[k, 1] + (s - arc[k]) * uy
    return (np.where(out, foot_x - uy * dc, x), np.where(out, foot_y + ux * dc, y),
            np.where(out, lane_heading, theta))


@dataclass(frozen=True)
class _EdgeLane:
    """A normal lane's data for ``bound_to_edge``: its centre line, the edge band, and for a straight
    lane (every segment within 1e-6 rad of the first) its start and unit direction."""

    line: np.ndarray
    band: tuple[float, float]
    straight: bool
    start: tuple[float, float]
    direction: tuple[float, float]
    length: float  # m along the centre line


def _edge_lane(roadmap: RoadMap, lane_id: str) -> _EdgeLane:
    line = np.asarray(roadmap.lanes[lane_id].centerline, float)
    seg = np.diff(line, axis=0)
    seg = seg[np.hypot(seg[:, 0], seg[:, 1]) > 1e-9]
    heading = np.arctan2(seg[:, 1], seg[:, 0]) if len(seg) else np.zeros(1)
    straight = bool(len(seg)) and bool(np.all(np.abs(wrap_angle(heading - heading[0])) < 1e-6))
    total = float(polyline_arclength(line)[-1]) if len(line) >= 2 else 0.0
    return _EdgeLane(line, edge_band(roadmap, lane_id), straight, (float(line[0, 0]), float(line[0, 1])),
                     (float(np.cos(heading[0])), float(np.sin(heading[0]))), total)


class JunctionLanes(LaneFollowing):
    """CTRV for every agent except vehicles on a junction-internal lane: those follow their lane
    and its successors (LaneFollowing's path, offset fading over LATERAL_FADE_S). A moving vehicle
    on a normal lane keeps to its edge (``bound_to_edge``; on straight lanes in one array pass)."""

    name = "ctrv_junction"
    internal_only = True

    def __init__(self, roadmap: RoadMap) -> None:
        super().__init__(roadmap)
        self._edge_lanes: dict[str, _EdgeLane] = {}

    def predict(self, agents: tuple[AgentTrack, ...], steps: int, dt: float) -> AgentForecast:
        forecast = super().predict(agents, steps, dt)
        lanes, cache = self.roadmap.lanes, self._edge_lanes
        straight: list[tuple[int, AgentTrack, _EdgeLane]] = []
        for m, i in enumerate(forecast.agent_index):
            ag = agents[i]
            lane = lanes.get(ag.lane_id)
            if (lane is None or lane.is_internal or not lane.allows_car or ag.kind == AgentKind.PEDESTRIAN
                    or forecast.static[m] or ag.v <= 0.0 or len(lane.centerline) < 2):
                continue
            if ag.lane_id not in cache:
                cache[ag.lane_id] = _edge_lane(self.roadmap, ag.lane_id)
            el = cache[ag.lane_id]
            if el.straight:
                straight.append((m, ag, el))
            else:
                forecast.x[m], forecast.y[m], forecast.theta[m] = bound_to_edge(
                    forecast.x[m], forecast.y[m], forecast.theta[m], el.line, el.band, 0.5 * ag.length,
                    0.5 * ag.width)
        if straight:
            self._bound_straight(forecast, straight)
        return forecast

    @staticmethod
    def _bound_straight(forecast: AgentForecast, rows: list[tuple[int, AgentTrack, _EdgeLane]]) -> None:
        """``bound_to_edge`` for agents on straight lanes, all at once (lane frame by dot products)."""
        m = np.array([r[0] for r in rows])
        col = lambda values: np.array(values, float)[:, None]  # noqa: E731
        px, py = col([r[2].start[0] for r in rows]), col([r[2].start[1] for r in rows])
        ux, uy = col([r[2].direction[0] for r in rows]), col([r[2].direction[1] for r in rows])
        x, y, theta = forecast.x[m], forecast.y[m], forecast.theta[m]
        rx, ry = x - px, y - py
        s, d = ux * rx + uy * ry, -uy * rx + ux * ry
        heading = np.arctan2(uy, ux)
        out, dc = _edge_clamp(s, d, theta, heading, col([r[2].length for r in rows]),
                              col([r[2].band[0] for r in rows]), col([r[2].band[1] for r in rows]),
                              col([0.5 * r[1].length for r in rows]), col([0.5 * r[1].width for r in rows]))
        if not out.any():
            return
        forecast.x[m] = np.where(out, px + ux * s - uy * dc, x)
        forecast.y[m] = np.where(out, py + uy * s + ux * dc, y)
        forecast.theta[m] = np.where(out, np.broadcast_to(heading, theta.shape), theta)


PREDICTORS = {"ctrv": ConstantVelocityTurnRate, "lane": LaneFollowing, "ctrv_junction": JunctionLanes}


def make_predictor(name: str, roadmap: RoadMap | None = None) -> Predictor:
    """The predictor called ``name`` (a key of PREDICTORS); 'lane' needs the RoadMap; 'ctrv_junction'
    without one is CTRV (no lane is known to be junction-internal)."""
    if name == "ctrv" or (name == "ctrv_junction" and roadmap is None):
        return ConstantVelocityTurnRate()
    if name in ("lane", "ctrv_junction"):
        if roadmap is None:
            raise ValueError(f"the '{name}' predictor needs a RoadMap")
        return PREDICTORS[name](roadmap)
    raise ValueError(f"unknown predictor '{name}' (known: {', '.join(PREDICTORS)})")


@dataclass(frozen=True)
class DisplacementErrors:
    """Open-loop prediction error over the agents that have a future: min over modes (m)."""

    ade: float  # mean over agents of the per-agent min-over-modes ADE
    fde: float  # mean over agents of the per-agent min-over-modes FDE
    per_agent_ade: dict[str, float]
    per_agent_fde: dict[str, float]


def displacement_errors(prediction: AgentForecast, actual: dict[str, np.ndarray]) -> DisplacementErrors:
    """ADE / FDE of ``prediction`` against ``actual`` box-centre positions id -> (T+1, 2).

    Rows aligned with the prediction's times (row 0 = now, excluded from the average); NaN rows
    (agent absent) are skipped; FDE is at the last valid row. Agents without any valid future
    row are left out; with none at all, ade = fde = NaN.
    """
    ade: dict[str, float] = {}
    fde: dict[str, float] = {}
    for m, aid in enumerate(prediction.agent_ids):
        fut = actual.get(aid)
        if fut is None:
            continue
        n = min(len(fut), prediction.x.shape[1])
        err = np.hypot(prediction.x[m, 1:n] - fut[1:n, 0], prediction.y[m, 1:n] - fut[1:n, 1])
        ok = np.isfinite(err)
        if not ok.any():
            continue
        a, f = float(err[ok].mean()), float(err[ok][-1])
        ade[aid] = min(ade.get(aid, np.inf), a)
        fde[aid] = min(fde.get(aid, np.inf), f)
    if not ade:
        return DisplacementErrors(float("nan"), float("nan"), {}, {})
    return DisplacementErrors(float(np.mean(list(ade.values()))), float(np.mean(list(fde.values()))), ade, fde)
