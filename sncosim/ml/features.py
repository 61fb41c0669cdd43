"""Ego-centric VectorNet polylines from an :class:`~sncosim.types.Observation`.

One pure function, :func:`extract_features`, is used for training (on observations rebuilt from
recorded frames) and in the closed loop (on the live observation), so both see identical inputs.

Frame: the ego's rear axle at the origin, its heading along +x (metres, radians).

Layout of one sample (P = total polylines, N = ``points_per_polyline``), all float32 / bool:

- ``points`` (P, N, 6): per point ``x, y, cos(heading), sin(heading), speed (m/s), t (s, <= 0)``.
  History polylines (ego, agents) are oldest first and end at the current state (t = 0); map
  polylines run along the direction of travel (crosswalks: around the outline) with speed = t = 0.
- ``point_mask`` (P, N): True where a point is real.
- ``attrs`` (P, 23): per polyline, see ``ATTR_*`` below: box length / width (lane width for lanes),
  speed limit, element type one-hot (6), agent kind one-hot (6), on-route flag, internal-lane flag,
  signal class one-hot (6).
- ``poly_mask`` (P,): True where a polyline is real. Slot 0 (the ego) is always real.
- ``ego`` (EGO_DIM,): the ego's current ``v`` (m/s), ``a`` (m/s^2), the current lane's speed limit and,
  with ``FeatureConfig.lane_relative`` (default), its signed lateral offset from the centre line of
  its current lane (m, + = left, clipped to +-LANE_OFFSET_CLIP_M) and its heading error to it (rad,
  wrapped); see :func:`lane_offset`. These two
  are what keeps a planner in its lane: in the polylines a 1 m offset is a 0.05 change of a point
  coordinate (scale 1/20 m) and the model learnt to ignore it (docs/ml.md, "Drift").
  With ``FeatureConfig.leader_inputs`` (default) two more: the gap (m) from the ego's front bumper to
  the nearest agent box ahead in its path along the route and that agent's speed along the route
  (m/s); see :func:`leader_ahead`. In the polylines a stopped car 2 m ahead differs from one 5 m
  ahead by 0.15 of a point coordinate, and the model crept into queues at red (docs/ml.md, "Leader").

Polyline slots are fixed: ``[ego | agents | lanes | crosswalks | stop lines | route]`` with the
caps of :class:`FeatureConfig`; each group is filled nearest first and padded with masks.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

from sncosim.geometry import polyline_arclength, project_to_polyline, wrap_angle
from sncosim.types import AgentKind, Observation

POINT_DIM = 6
# bump when extract_features computes something else for the same FeatureConfig: the dataset's
# feature caches are keyed on it (2: ego lateral offset / heading error to the current lane;
# 3: the route in route_polylines pieces; 4: the leader gap and speed)
FEATURES_VERSION = 4
# polyline element types
ELEMENT_TYPES = ("ego", "agent", "lane", "crosswalk", "stop_line", "route")
AGENT_KINDS = tuple(k.value for k in AgentKind)  # car bus truck cyclist motorcycle pedestrian
# SUMO link letters grouped into classes a planner cares about (see docs/ml.md)
SIGNAL_CLASSES = ("none", "go_priority", "go_yield", "amber", "red", "stop")
SIGNAL_OF_LINK = {
    "G": "go_priority",
    "M": "go_priority",
    "g": "go_yield",
    "m": "go_yield",
    "w": "go_yield",
    "o": "go_yield",
    "O": "go_yield",
    "y": "amber",
    "Y": "amber",
    "u": "red",
    "r": "red",
    "s": "stop",
    "=": "stop",
}
ATTR_LENGTH, ATTR_WIDTH, ATTR_SPEED_LIMIT = 0, 1, 2
ATTR_TYPE = 3
ATTR_KIND = ATTR_TYPE + len(ELEMENT_TYPES)
ATTR_ON_ROUTE = ATTR_KIND + len(AGENT_KINDS)
ATTR_INTERNAL = ATTR_ON_ROUTE + 1
ATTR_SIGNAL = ATTR_INTERNAL + 1
ATTR_DIM = ATTR_SIGNAL + len(SIGNAL_CLASSES)  # 23
EGO_DIM_LEGACY = 3  # v, a, speed limit (checkpoints written before lane_relative)
EGO_DIM_LANE = 5  # + lateral offset, heading error to the route centre line (checkpoints before leader_inputs)
EGO_DIM = 7  # + gap to the leader in the ego's path, its speed along the route
EGO_LATERAL, EGO_HEADING = 3, 4
EGO_GAP, EGO_LEAD_SPEED = 5, 6
LEADER_RANGE_M = 60.0  # m of route ahead searched for a leader; also the gap when there is none
LEADER_MIN_GAP_M = -2.0  # m: the gap input is clipped here (boxes overlapping)
LEADER_PATH_MARGIN_M = 0.3  # m either side of the ego's half width: an agent box reaching in is in its path
LANE_OFFSET_CLIP_M = 4.0  # m: beyond this the ego is not on the route lane any more
ROUTE_PROJECTION_WINDOW_M = 30.0  # m of route either side of route_progress searched for the foot point


@dataclass(frozen=True)
class FeatureConfig:
    """Caps and windows of the feature extractor. Stored in every checkpoint."""

    history_steps: int = 10  # points of ego / agent history (current state included)
    history_dt: float = 0.1  # s between history samples of the observation
    points_per_polyline: int = 10  # N; >= history_steps
    max_agents: int = 20
    agent_radius: float = 60.0  # m
    max_lanes: int = 24
    lane_radius: float = 60.0  # m, lanes whose centre line comes this close
    lane_behind: float = 15.0  # m of each lane kept behind the ego's projection
    lane_ahead: float = 55.0  # m kept ahead of it
    max_crosswalks: int = 4
    max_stop_lines: int = 4
    route_behind: float = 10.0  # m
    route_ahead: float = 80.0  # m
    lane_relative: bool = True  # ego lateral offset / heading error inputs (False: checkpoints before them)
    # route window split into this many polylines of points_per_polyline points each. One polyline
    # spaces its points 10 m apart, and its chords cut a tight turn's inside by up to 1.7 m (arterial
    # J1's right turn); 4 cut it by 0.26 m (docs/ml.md, "Route resolution"). 1: checkpoints before.
    route_polylines: int = 4
    # the leader gap / speed ego inputs (False: checkpoints before them); needs lane_relative
    leader_inputs: bool = True

    def __post_init__(self) -> None:
        if self.points_per_polyline < self.history_steps:
            raise ValueError("FeatureConfig: points_per_polyline must be >= history_steps")
        if self.route_polylines < 1:
            raise ValueError("FeatureConfig: route_polylines must be >= 1")
        if self.leader_inputs and not self.lane_relative:
            raise ValueError("FeatureConfig: leader_inputs needs lane_relative")

    @property
    def num_polylines(self) -> int:
        return 1 + self.max_agents + self.max_lanes + self.max_crosswalks + self.max_stop_lines + self.route_polylines

    def slots(self) -> dict[str, slice]:
        """Slot range of each polyline group."""
        out, i = {}, 0
        for name, n in (
            ("ego", 1),
            ("agents", self.max_agents),
            ("lanes", self.max_lanes),
            ("crosswalks", self.max_crosswalks),
            ("stop_lines", self.max_stop_lines),
            ("route", self.route_polylines),
        ):
            out[name] = slice(i, i + n)
            i += n
        return out

    @property
    def ego_dim(self) -> int:
        if not self.lane_relative:
            return EGO_DIM_LEGACY
        return EGO_DIM if self.leader_inputs else EGO_DIM_LANE

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Features:
    """One sample (or a batch, with a leading batch dimension). See the module docstring."""

    points: np.ndarray
    point_mask: np.ndarray
    attrs: np.ndarray
    poly_mask: np.ndarray
    ego: np.ndarray

    @staticmethod
    def stack(items: list[Features]) -> Features:
        return Features(*(np.stack([getattr(f, n) for f in items]) for n in FEATURE_FIELDS))


FEATURE_FIELDS = ("points", "point_mask", "attrs", "poly_mask", "ego")


def signal_class(link_state: str) -> int:
    """Index into SIGNAL_CLASSES of one SUMO link letter ('' -> none)."""
    return SIGNAL_CLASSES.index(SIGNAL_OF_LINK.get(link_state, "none")) if link_state else 0


class _Frame:
    """World -> ego frame (rear axle at origin, heading +x)."""

    def __init__(self, x: float, y: float, theta: float) -> None:
        self.x, self.y, self.theta = x, y, theta
        self.c, self.s = np.cos(theta), np.sin(theta)

    def xy(self, pts: np.ndarray) -> np.ndarray:
        dx = pts[..., 0] - self.x
        dy = pts[..., 1] - self.y
        out = np.empty((*dx.shape, 2))
        out[..., 0] = self.c * dx + self.s * dy
        out[..., 1] = -self.s * dx + self.c * dy
        return out

    def heading(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(theta) - self.theta


def _polyline_heading(p: np.ndarray) -> np.ndarray:
    """Direction (N,) at each vertex of a (N, 2) polyline (last segment's for the end)."""
    if len(p) < 2:
        return np.zeros(len(p))
    h = np.empty(len(p))
    h[:-1] = np.arctan2(p[1:, 1] - p[:-1, 1], p[1:, 0] - p[:-1, 0])  # the segments' directions
    h[-1] = h[-2]
    return h


def _window(line: np.ndarray, s_from: float, s_to: float, n: int, arc: np.ndarray | None = None) -> np.ndarray:
    """``n`` points equally spaced in arc length over [s_from, s_to] of a polyline (clamped)."""
    if arc is None:
        arc = polyline_arclength(line)
    s_from = max(s_from, 0.0)
    s_to = min(s_to, float(arc[-1]))
    if s_to <= s_from:
        s_to = s_from
    s = np.linspace(s_from, s_to, n)
    return np.stack([np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])], axis=-1)


def _fill_history(dst: np.ndarray, mask: np.ndarray, xy, theta, v, t) -> None:
    h = len(xy)
    dst[:h, 0:2] = xy
    dst[:h, 2] = np.cos(theta)
    dst[:h, 3] = np.sin(theta)
    dst[:h, 4] = v
    dst[:h, 5] = t
    mask[:h] = True


def _fill_path(dst: np.ndarray, mask: np.ndarray, xy: np.ndarray) -> None:
    h = _polyline_heading(xy)
    n = len(xy)
    dst[:n, 0:2] = xy
    dst[:n, 2] = np.cos(h)
    dst[:n, 3] = np.sin(h)
    mask[:n] = True


def _lane_windows(lanes, ex: float, ey: float, cfg: FeatureConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest lanes (indices, nearest first, within ``lane_radius``) and their windows' x and y (L, N).

    All lanes are projected at once: their vertices are concatenated with arc lengths offset so
    that lanes never interpolate into each other.
    """
    n_pts = cfg.points_per_polyline
    lines = [np.asarray(ln.centerline, dtype=float) for ln in lanes]
    counts = np.array([len(p) for p in lines])
    allp = np.concatenate(lines)
    seg_d = np.diff(allp, axis=0)
    seg_len = np.hypot(seg_d[:, 0], seg_d[:, 1])
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    last = first + counts - 1
    valid = np.ones(len(seg_d), dtype=bool)
    valid[last[:-1]] = False  # the "segment" from one lane's end to the next lane's start
    seg_len_v = np.where(valid, seg_len, 0.0)
    gap = 1.0  # m between lanes in the global arc length
    cum = np.concatenate([[0.0], np.cumsum(seg_len_v + np.where(valid, 0.0, gap))])
    rel = np.array([ex, ey]) - allp[:-1]
    l2 = np.maximum(seg_len**2, 1e-12)
    # x + y of two columns = .sum(-1) over them (same additions), without a short-axis reduction
    # np.minimum(np.maximum()) is np.clip's definition, minus its python wrapper
    u = np.minimum(np.maximum((rel[:, 0] * seg_d[:, 0] + rel[:, 1] * seg_d[:, 1]) / l2, 0.0), 1.0)
    foot = allp[:-1] + u[:, None] * seg_d
    off2 = (foot - np.array([ex, ey])) ** 2
    dist2 = np.where(valid, off2[:, 0] + off2[:, 1], np.inf)
    lane_of_seg = np.repeat(np.arange(len(lines)), counts)[:-1]
    # per-lane best segment (a lane's segments are contiguous, the bridge after it is inf)
    best = np.minimum.reduceat(dist2, first)
    is_best = dist2 == best[lane_of_seg]
    seg_idx = np.full(len(lines), -1)
    cand = np.nonzero(is_best & valid)[0]
    seg_idx[lane_of_seg[cand[::-1]]] = cand[::-1]  # first best segment of each lane
    dist = np.sqrt(best)
    order = np.argsort(dist, kind="stable")
    order = order[(dist[order] <= cfg.lane_radius) & (seg_idx[order] >= 0)][: cfg.max_lanes]
    if len(order) == 0:
        return order, np.zeros((0, n_pts)), np.zeros((0, n_pts))
    si = seg_idx[order]
    s0 = cum[si] + u[si] * seg_len[si]
    lo = cum[first[order]]
    hi = cum[last[order]]
    s_from = np.minimum(np.maximum(s0 - cfg.lane_behind, lo), hi)
    s_to = np.minimum(np.maximum(s0 + cfg.lane_ahead, lo), hi)
    s = s_from[:, None] + (s_to - s_from)[:, None] * _unit_steps(n_pts)[None]
    return order, np.interp(s, cum, allp[:, 0]), np.interp(s, cum, allp[:, 1])


@functools.lru_cache(maxsize=8)
def _unit_steps(n: int) -> np.ndarray:
    """np.linspace(0, 1, n), made once (read-only)."""
    out = np.linspace(0.0, 1.0, n)
    out.flags.writeable = False
    return out


def extract_features(obs: Observation, cfg: FeatureConfig) -> Features:
    """The ego-centric polylines of one observation (float32 / bool numpy; see module doc)."""
    P, N = cfg.num_polylines, cfg.points_per_polyline
    H = cfg.history_steps
    pts = np.zeros((P, N, POINT_DIM), dtype=np.float64)
    pmask = np.zeros((P, N), dtype=bool)
    attrs = np.zeros((P, ATTR_DIM), dtype=np.float32)
    polymask = np.zeros(P, dtype=bool)
    slots = cfg.slots()
    e = obs.ego
    fr = _Frame(e.x, e.y, e.theta)

    # ego history (rear axle)
    hist = np.asarray(obs.ego_history, dtype=float)[-H:]
    if len(hist) == 0:
        hist = np.array([[obs.time, e.x, e.y, e.theta, e.v]])
    _fill_history(pts[0], pmask[0], fr.xy(hist[:, 1:3]), fr.heading(hist[:, 3]), hist[:, 4], hist[:, 0] - obs.time)
    polymask[0] = True
    attrs[0, ATTR_LENGTH] = obs.vehicle.length
    attrs[0, ATTR_WIDTH] = obs.vehicle.width
    attrs[0, ATTR_SPEED_LIMIT] = obs.speed_limit
    attrs[0, ATTR_TYPE + 0] = 1.0
    attrs[0, ATTR_ON_ROUTE] = 1.0

    # agents, nearest first (one batched transform for all histories)
    if obs.agents and cfg.max_agents:
        axy = np.array([[a.x, a.y] for a in obs.agents])
        dist = np.hypot(axy[:, 0] - e.x, axy[:, 1] - e.y)
        near = np.argsort(dist, kind="stable")
        order = near[dist[near] <= cfg.agent_radius][: cfg.max_agents].tolist()
        t_hist = -cfg.history_dt * np.arange(H - 1, -1, -1)
        base = slots["agents"].start
        hists = []
        for i in order:
            a = obs.agents[i]
            ah = np.asarray(a.history, dtype=float).reshape(-1, 4)[-H:]
            hists.append(ah if len(ah) else np.array([[a.x, a.y, a.theta, a.v]]))
        if hists:
            allh = np.concatenate(hists)
            lens = np.array([len(h) for h in hists])
            # (slot, point) of every history point: agent j's n points fill points 0..n-1 of slot base + j
            ks = base + np.repeat(np.arange(len(hists)), lens)
            ps = np.arange(len(allh)) - np.repeat(np.cumsum(lens) - lens, lens)
            allth = allh[:, 2] - fr.theta
            pts[ks, ps, 0:2] = fr.xy(allh[:, 0:2])
            pts[ks, ps, 2] = np.cos(allth)
            pts[ks, ps, 3] = np.sin(allth)
            pts[ks, ps, 4] = allh[:, 3]
            pts[ks, ps, 5] = t_hist[H - np.repeat(lens, lens) + ps]
            pmask[ks, ps] = True
            slot = base + np.arange(len(hists))
            polymask[slot] = True
            agents = [obs.agents[i] for i in order]
            kinds = [a.kind.value if isinstance(a.kind, AgentKind) else str(a.kind) for a in agents]
            attrs[slot, ATTR_LENGTH] = [a.length for a in agents]
            attrs[slot, ATTR_WIDTH] = [a.width for a in agents]
            attrs[slot, ATTR_TYPE + 1] = 1.0
            attrs[slot, [ATTR_KIND + (AGENT_KINDS.index(k) if k in AGENT_KINDS else 0) for k in kinds]] = 1.0

    # signal class per lane from the links ahead (from lane and internal via lane)
    lane_signal: dict[str, int] = {}
    for link in obs.links_ahead:
        c = signal_class(link.state)
        for lid in (link.from_lane, link.via_lane):
            if lid and lid not in lane_signal:
                lane_signal[lid] = c

    # lanes: window around the ego's projection, nearest first (vectorised over lanes)
    lanes = [ln for ln in obs.lanes if len(ln.centerline) >= 2]
    if lanes and cfg.max_lanes:
        sel, win_x, win_y = _lane_windows(lanes, e.x, e.y, cfg)
        base = slots["lanes"].start
        if len(sel):
            k = base + np.arange(len(sel))
            rows = pts[base : base + len(sel)]  # (L, N, 6) view
            dx, dy = win_x - fr.x, win_y - fr.y  # _Frame.xy, written in place
            rows[..., 0] = fr.c * dx + fr.s * dy
            rows[..., 1] = -fr.s * dx + fr.c * dy
            h = np.arctan2(np.diff(rows[..., 1], axis=1), np.diff(rows[..., 0], axis=1))  # (L, N - 1)
            rows[:, :-1, 2] = np.cos(h)
            rows[:, :-1, 3] = np.sin(h)
            rows[:, -1, 2:4] = rows[:, -2, 2:4]  # the last point takes the last segment's heading
            pmask[base : base + len(sel)] = True
            polymask[base : base + len(sel)] = True
            sel_lanes = [lanes[li] for li in sel]
            attrs[k, ATTR_WIDTH] = [lane.width for lane in sel_lanes]
            attrs[k, ATTR_SPEED_LIMIT] = [lane.speed_limit for lane in sel_lanes]
            attrs[k, ATTR_TYPE + 2] = 1.0
            attrs[k, ATTR_ON_ROUTE] = [float(obs.route.covers(lane)) for lane in sel_lanes]
            attrs[k, ATTR_INTERNAL] = [float(lane.is_internal) for lane in sel_lanes]
            attrs[k, [ATTR_SIGNAL + lane_signal.get(lane.id, 0) for lane in sel_lanes]] = 1.0

    # crosswalks: outline, nearest first
    if obs.crosswalks and cfg.max_crosswalks:
        cand = []
        for cw in obs.crosswalks:
            poly = np.asarray(cw.polygon, dtype=float)
            if len(poly) < 2:
                continue
            cand.append((float(np.min(np.hypot(poly[:, 0] - e.x, poly[:, 1] - e.y))), poly))
        cand.sort(key=lambda c: c[0])
        base = slots["crosswalks"].start
        for j, (_, poly) in enumerate(cand[: cfg.max_crosswalks]):
            k = base + j
            _fill_path(pts[k], pmask[k], fr.xy(_window(poly, 0.0, np.inf, N)))
            polymask[k] = True
            attrs[k, ATTR_TYPE + 3] = 1.0

    # stop lines of the links ahead, one per from-lane, nearest first
    if obs.links_ahead and cfg.max_stop_lines:
        seen, cand = set(), []
        for link in sorted(obs.links_ahead, key=lambda lk: lk.distance):
            sl = np.asarray(link.stop_line, dtype=float)
            if link.from_lane in seen or sl.shape != (2, 2):
                continue
            seen.add(link.from_lane)
            cand.append((link, sl))
        base = slots["stop_lines"].start
        for j, (link, sl) in enumerate(cand[: cfg.max_stop_lines]):
            k = base + j
            _fill_path(pts[k], pmask[k], fr.xy(sl))
            polymask[k] = True
            attrs[k, ATTR_TYPE + 4] = 1.0
            attrs[k, ATTR_ON_ROUTE] = 1.0
            attrs[k, ATTR_SIGNAL + signal_class(link.state)] = 1.0

    # route around the ego, in route_polylines consecutive pieces (a piece past the route's end is
    # left empty; the last real piece ends at the route's end)
    route = np.asarray(obs.route.centerline, dtype=float)
    if len(route) >= 2:
        arc = np.asarray(obs.route.arclength, dtype=float)
        if len(arc) != len(route):
            arc = polyline_arclength(route)
        s0 = float(obs.route_progress)
        lo, hi = max(s0 - cfg.route_behind, 0.0), min(s0 + cfg.route_ahead, float(arc[-1]))
        bounds = np.linspace(s0 - cfg.route_behind, s0 + cfg.route_ahead, cfg.route_polylines + 1)
        spans = [(max(bounds[j], lo), min(bounds[j + 1], hi)) for j in range(cfg.route_polylines)]
        spans = spans[:1] + [(a, b) for a, b in spans[1:] if b > a]  # the first is kept (as _window does)
        s = np.stack([np.linspace(a, max(a, b), N) for a, b in spans])  # (K, N): _window's samples, one interp
        xy = fr.xy(np.stack([np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1])], axis=-1))
        for k, piece in zip(range(slots["route"].start, slots["route"].stop), xy):
            _fill_path(pts[k], pmask[k], piece)
            polymask[k] = True
            attrs[k, ATTR_TYPE + 5] = 1.0
            attrs[k, ATTR_ON_ROUTE] = 1.0
            attrs[k, ATTR_SPEED_LIMIT] = obs.speed_limit

    ego = [e.v, e.a, obs.speed_limit]
    if cfg.lane_relative:
        ego += list(lane_offset(obs))
    if cfg.leader_inputs:
        ego += list(leader_ahead(obs))
    return Features(pts.astype(np.float32), pmask, attrs, polymask, np.array(ego, dtype=np.float32))


def _signed_offset(line: np.ndarray, x: float, y: float) -> tuple[float, float]:
    """Signed distance (m, + = left) of (x, y) from the extended line of the polyline segment nearest
    to it, and that segment's heading (rad). Extending the segment keeps the offset continuous where
    the point lies before the first or beyond the last vertex (a rear axle still behind the start of
    the lane SUMO already puts the front bumper on)."""
    p0, seg = line[:-1], np.diff(line, axis=0)
    l2 = np.maximum((seg**2).sum(-1), 1e-12)
    rel = np.array([x, y]) - p0
    u = np.clip((rel * seg).sum(-1) / l2, 0.0, 1.0)
    k = int(np.argmin(((rel - u[:, None] * seg) ** 2).sum(-1)))
    d = (seg[k, 0] * rel[k, 1] - seg[k, 1] * rel[k, 0]) / np.sqrt(l2[k])
    return float(d), float(np.arctan2(seg[k, 1], seg[k, 0]))


def lane_offset(obs: Observation) -> tuple[float, float]:
    """Signed lateral offset (m, + = left, clipped to +-LANE_OFFSET_CLIP_M) of the ego's rear axle
    from the centre line of its current lane (``obs.ego_lane_id``) and its heading error to it
    (rad, wrapped). Falls back to the route centre line near ``route_progress`` when the lane is not
    among ``obs.lanes``; (0, 0) without either. The current lane, not the route: a car on the
    route's edge may drive in another lane than the one the route line follows."""
    e = obs.ego
    line = None
    for ln in obs.lanes:
        if ln.id == obs.ego_lane_id and len(ln.centerline) >= 2:
            line = np.asarray(ln.centerline, dtype=float)
            break
    if line is None:
        route = np.asarray(obs.route.centerline, dtype=float)
        if len(route) < 2:
            return 0.0, 0.0
        arc = np.asarray(obs.route.arclength, dtype=float)
        if len(arc) != len(route):
            arc = polyline_arclength(route)
        s0 = float(obs.route_progress)
        lo = max(int(np.searchsorted(arc, s0 - ROUTE_PROJECTION_WINDOW_M)) - 1, 0)
        hi = min(int(np.searchsorted(arc, s0 + ROUTE_PROJECTION_WINDOW_M)) + 1, len(route) - 1)
        line = route[lo : max(hi, lo + 1) + 1]
    d, h = _signed_offset(line, e.x, e.y)
    return float(np.clip(d, -LANE_OFFSET_CLIP_M, LANE_OFFSET_CLIP_M)), float(wrap_angle(e.theta - h))


def leader_ahead(obs: Observation) -> tuple[float, float]:
    """(gap m, speed m/s) of the nearest agent ahead in the ego's path: the gap from the ego's front
    bumper to the nearest corner of the agent's box, along the route centre line, clipped to
    [LEADER_MIN_GAP_M, LEADER_RANGE_M]; the speed is the agent's along the route there. In the path:
    a box corner within the ego's half width + LEADER_PATH_MARGIN_M of the route line, or the box
    straddling it (corners on both sides). The route line, not the ego's lane: an ego in another lane
    of a route edge sees that lane's leader only where its box reaches the route line's corridor
    (docs/ml.md, "Leader": a shifted corridor was tried and not kept). None within LEADER_RANGE_M:
    (LEADER_RANGE_M, speed limit)."""
    none = (LEADER_RANGE_M, float(obs.speed_limit))
    route = np.asarray(obs.route.centerline, dtype=float)
    if len(route) < 2 or not obs.agents:
        return none
    arc = np.asarray(obs.route.arclength, dtype=float)
    if len(arc) != len(route):
        arc = polyline_arclength(route)
    front = float(obs.route_progress) + obs.vehicle.front_from_rear_axle
    lo = max(int(np.searchsorted(arc, obs.route_progress - 5.0)) - 1, 0)
    hi = min(int(np.searchsorted(arc, front + LEADER_RANGE_M)) + 1, len(route) - 1)
    if hi <= lo:
        return none
    line, sub_arc = route[lo : hi + 1], arc[lo : hi + 1]
    a = obs.agents
    xy = np.array([[ag.x, ag.y] for ag in a])
    near = np.hypot(xy[:, 0] - obs.ego.x, xy[:, 1] - obs.ego.y) <= LEADER_RANGE_M + 10.0
    if not near.any():
        return none
    idx = np.nonzero(near)[0]
    th = np.array([a[i].theta for i in idx])
    hl = np.array([a[i].length for i in idx]) / 2
    hw = np.array([a[i].width for i in idx]) / 2
    c, s_ = np.cos(th), np.sin(th)
    sx, sy = np.array([1, 1, -1, -1]), np.array([1, -1, 1, -1])
    cx = xy[idx, 0:1] + sx * hl[:, None] * c[:, None] - sy * hw[:, None] * s_[:, None]  # (M, 4)
    cy = xy[idx, 1:2] + sx * hl[:, None] * s_[:, None] + sy * hw[:, None] * c[:, None]
    s_c, d_c, seg = project_to_polyline(np.stack([cx.ravel(), cy.ravel()], axis=-1), line, sub_arc)
    s_c, d_c = s_c.reshape(-1, 4), d_c.reshape(-1, 4)
    reach = obs.vehicle.width / 2 + LEADER_PATH_MARGIN_M
    in_path = (np.abs(d_c).min(axis=1) <= reach) | ((d_c.min(axis=1) < 0) & (d_c.max(axis=1) > 0))
    ahead = s_c.max(axis=1) > front  # some of the box is ahead of the front bumper
    ok = in_path & ahead & (s_c.min(axis=1) < sub_arc[-1] - 1e-6)  # not merely clamped to the window's end
    if not ok.any():
        return none
    gaps = s_c.min(axis=1) - front
    j = int(np.argmin(np.where(ok, gaps, np.inf)))
    seg_j = int(seg.reshape(-1, 4)[j, int(np.argmin(s_c[j]))])
    heading = np.arctan2(line[seg_j + 1, 1] - line[seg_j, 1], line[seg_j + 1, 0] - line[seg_j, 0])
    speed = float(a[idx[j]].v * np.cos(th[j] - heading))
    return float(np.clip(gaps[j], LEADER_MIN_GAP_M, LEADER_RANGE_M)), speed
