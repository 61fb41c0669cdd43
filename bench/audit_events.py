"""Independent audit of the events in a results folder (issue 9).

Recomputes every event of every ok row of ``DIR/results.parquet`` -- collision, collision_agent,
collision_static, collision_kerb, collision_at_fault, close_call, discomfort_braking, passiveness,
off_route -- from the trace Parquet files, the reference ego and the network ``.net.xml`` (plain XML
parsing), using only the definitions written in ``docs/results.md`` ("Event definitions") and its
own numpy/shapely code. Nothing from ``sncosim`` is imported (scenario files are read with
tomllib); a ``via_junction`` ego route, which only the scenario code can draw, is the one exception
(``sncosim.scenario.expand_scenes``, route drawing only, no metric).

    PYTHONPATH=. python -m bench.audit_events DIR [--root DIR_OF_THE_RUN] [--show 3] [--json OUT] [--float-union]

Prints per event: rows compared / agreeing / disagreeing and the first disagreements with both
values, then the share of rows on which every event agrees. Exit code 0 when that share is
>= 99 % (issue 9's bar), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import shapely
import tomllib
from shapely.geometry import LineString, MultiLineString, Polygon

# --- thresholds, all as written in docs/results.md "Event definitions" (the paper's, section IV-B) ---
COLLISION_M = 0.05  # m: box-to-box or box-to-kerb distance that is a collision (paper: 5 cm)
STATIC_SPEED_MPS = 0.1  # m/s: an agent below this at every logged step is a static obstacle
STOPPED_MPS = 0.05  # m/s: nuPlan's stopped ego / stopped track
REAR_ANGLE_DEG = 150.0  # deg: agent centre this far off the ego heading (from the rear axle) = rear-ended
CLOSE_M = 0.25  # m: close-call distance
TTC_S = 1.5  # s
HEADWAY_S = 1.0  # s
SSM_RANGE_M = 60.0  # m: --device.ssm.range
FOLLOW_LAT_MARGIN_M = 0.2  # m each side of the ego's width
FOLLOW_MAX_DEG = 45.0  # deg: a leader heads within this of the path
CROSS_MIN_DEG = 10.0  # deg: a heading line meeting the path at >= this is a crossing foe
TGAP_MIN_SPEED = 0.5  # m/s: headway only while the ego drives faster
JERK_MPS3 = -5.0  # m/s^3: discomfort braking
PASSIVE_MPS = 5.0  # m/s slower than the reference while behind it
OFF_ROUTE_M = 10.0  # m from the nearest route lane centre line
EGO_LENGTH_M, EGO_WIDTH_M, EGO_CENTRE_AHEAD_M = 4.8, 1.9, 1.4  # VehicleParams as the docs state
ENVELOPE_STEP_M = 0.25  # m between sampled positions of the swept car
ENVELOPE_MARGIN_M = 0.06  # m the swept area is widened by (5 cm + 1 cm sampling)
DEFAULT_LANE_WIDTH_M = 3.2  # SUMO's default lane width
SNAP_M = 1e-3  # m: grid the road surface's union is computed on (exact to 0.5 mm, no float seams)
VEHICLE_KINDS = ("ego", "car", "truck", "bus", "cyclist")  # SSM ignores persons
EVENTS = (
    "collision",
    "collision_agent",
    "collision_static",
    "collision_kerb",
    "collision_at_fault",
    "close_call",
    "discomfort_braking",
    "passiveness",
    "off_route",
)


# ------------------------------------------------------------------------------------------ network
@dataclass(frozen=True)
class NetLane:
    id: str
    edge: str
    index: int
    shape: np.ndarray  # (n, 2) m
    width: float  # m
    car: bool
    internal: bool


@dataclass(frozen=True)
class Net:
    lanes: dict[str, NetLane]
    edge_lanes: dict[str, tuple[str, ...]]  # edge -> lane ids by index
    junctions: tuple[np.ndarray, ...]  # polygons of non-dead-end junctions
    # (from edge, to edge) -> [(from lane id, to lane id, (via lane ids...))]
    connections: dict[tuple[str, str], list[tuple[str, str, tuple[str, ...]]]]


def _shape(s: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in s.split()], dtype=float)


def _allows_passenger(lane: ET.Element) -> bool:
    allow, disallow = lane.get("allow"), lane.get("disallow")
    if allow is not None:
        return bool({"passenger", "all"} & set(allow.split()))
    if disallow is not None:
        return not ({"passenger", "all"} & set(disallow.split()))
    return True


@lru_cache(maxsize=8)
def load_net(path: str) -> Net:
    root = ET.parse(path).getroot()
    lanes: dict[str, NetLane] = {}
    edge_lanes: dict[str, tuple[str, ...]] = {}
    for e in root.iter("edge"):
        func = e.get("function", "")
        if func in ("crossing", "walkingarea"):
            continue
        ids = []
        for ln in e.iter("lane"):
            lanes[ln.get("id")] = NetLane(
                ln.get("id"),
                e.get("id"),
                int(ln.get("index")),
                _shape(ln.get("shape")),
                float(ln.get("width", DEFAULT_LANE_WIDTH_M)),
                _allows_passenger(ln),
                func == "internal",
            )
            ids.append(ln.get("id"))
        edge_lanes[e.get("id")] = tuple(ids)
    junctions = tuple(
        _shape(j.get("shape"))
        for j in root.iter("junction")
        if j.get("type") not in ("dead_end", "internal") and j.get("shape") and len(j.get("shape").split()) >= 3
    )
    raw = [c.attrib for c in root.iter("connection")]
    nxt_via: dict[str, str] = {}  # internal lane -> the next internal lane of its chain
    for c in raw:
        if c["from"].startswith(":") and c.get("via"):
            nxt_via[f"{c['from']}_{c['fromLane']}"] = c["via"]
    conns: dict[tuple[str, str], list] = {}
    for c in raw:
        if c["from"].startswith(":") or not c.get("via"):
            continue
        fl, tl = f"{c['from']}_{c['fromLane']}", f"{c['to']}_{c['toLane']}"
        if fl not in lanes or tl not in lanes or not (lanes[fl].car and lanes[tl].car):
            continue
        chain = [c["via"]]
        while chain[-1] in nxt_via and len(chain) < 10:
            chain.append(nxt_via[chain[-1]])
        conns.setdefault((c["from"], c["to"]), []).append((fl, tl, tuple(v for v in chain if v in lanes)))
    return Net(lanes, edge_lanes, junctions, conns)


def _arc(line: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])


def _at(line: np.ndarray, cum: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(s, cum, line[:, 0]), np.interp(s, cum, line[:, 1])])


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    out = [parts[0]]
    for p in parts[1:]:
        out.append(p[1:] if np.allclose(out[-1][-1], p[0]) else p)
    line = np.concatenate(out)
    keep = np.concatenate([[True], np.hypot(*np.diff(line, axis=0).T) > 1e-9])
    return line[keep]


def _swept_boxes(path: np.ndarray, start_s: float) -> list[np.ndarray]:
    """Boxes of the ego's size with the front bumper on ``path`` from arc ``start_s`` to its end,
    heading from the point 4.8 m behind along the path (docs: "placed as SUMO places vehicles")."""
    cum = _arc(path)
    if cum[-1] <= start_s:
        return []
    s = np.arange(start_s, cum[-1] + 1e-9, ENVELOPE_STEP_M)
    front = _at(path, cum, s)
    back = _at(path, cum, np.maximum(s - EGO_LENGTH_M, 0.0))
    u = front - back
    n = np.hypot(u[:, 0], u[:, 1])
    ok = n > 1e-6
    u = u[ok] / n[ok, None]
    front = front[ok]
    return list(_box_corners(front - u * EGO_LENGTH_M / 2, u, EGO_LENGTH_M, EGO_WIDTH_M))


def _box_corners(c: np.ndarray, u: np.ndarray, length, width) -> np.ndarray:
    """(n, 4, 2) corners of boxes with centres c (n, 2), unit headings u (n, 2)."""
    length = np.broadcast_to(np.asarray(length, float), (len(c),))[:, None]
    width = np.broadcast_to(np.asarray(width, float), (len(c),))[:, None]
    v = np.column_stack([-u[:, 1], u[:, 0]])
    lo, wo = u * length / 2, v * width / 2
    return np.stack([c + lo + wo, c - lo + wo, c - lo - wo, c + lo - wo], axis=1)


@lru_cache(maxsize=8)
def road_surface(path: str, snap_m: float | None = SNAP_M):
    """docs/results.md collision_kerb: car lanes (flat caps) + junctions + the ego-sized swept area
    along every car lane and junction connection, that swept area widened by 6 cm."""
    net = load_net(path)
    parts = [
        LineString(ln.shape).buffer(ln.width / 2, cap_style="flat")
        for ln in net.lanes.values()
        if ln.car and len(ln.shape) >= 2
    ]
    parts += [Polygon(j).buffer(0) for j in net.junctions]
    # snapped to a 1 mm grid: the exact union has no seam between adjacent lanes, but a float union
    # of lane rectangles whose shared edge differs by 1e-14 m (146.79999999999998 vs 146.8) leaves a
    # zero-width hole there, a "kerb" in the middle of the road (the audit's first finding)
    bare = shapely.union_all(parts, grid_size=snap_m)
    boxes = []
    for ln in net.lanes.values():
        if ln.car and not ln.internal:
            boxes += _swept_boxes(ln.shape, EGO_LENGTH_M)
    for conns in net.connections.values():
        for fl, tl, chain in conns:
            a, b = net.lanes[fl].shape, net.lanes[tl].shape
            ca = _arc(a)
            tail = _at(a, ca, np.linspace(max(ca[-1] - EGO_LENGTH_M, 0), ca[-1], 6))
            cb = _arc(b)
            head = _at(b, cb, np.linspace(0, min(cb[-1], EGO_LENGTH_M + 1.0), 6))
            p = _cat([tail] + [net.lanes[v].shape for v in chain] + [head])
            boxes += _swept_boxes(p, float(_arc(tail)[-1]))
    swept = shapely.union_all(shapely.polygons(np.array(boxes))).buffer(ENVELOPE_MARGIN_M)
    surface = shapely.union_all([bare, swept], grid_size=snap_m)
    eroded = surface.buffer(-COLLISION_M)
    shapely.prepare(surface)
    shapely.prepare(eroded)
    return surface, eroded


# ---------------------------------------------------------------------------------- route and path
def route_lane_lines(net: Net, edges: tuple[str, ...]) -> MultiLineString:
    """Every car lane of every route edge + every junction lane of a car connection between
    consecutive route edges (docs: off_route)."""
    lines = [net.lanes[i].shape for e in edges for i in net.edge_lanes.get(e, ()) if net.lanes[i].car]
    for a, b in zip(edges, edges[1:]):
        for _, _, chain in net.connections.get((a, b), []):
            lines += [net.lanes[v].shape for v in chain]
    return MultiLineString([ln for ln in lines if len(ln) >= 2])


def route_centre_line(net: Net, edges: tuple[str, ...]) -> np.ndarray:
    """One lane per edge, chosen backwards (docs do not say how: see the report), joined by the
    junction lanes of the connections between them."""
    n = len(edges)
    car = [[i for i in net.edge_lanes[e] if net.lanes[i].car] for e in edges]
    chosen = [""] * n
    vias: list[tuple[str, ...]] = [()] * n
    chosen[-1] = car[-1][0]
    for i in range(n - 2, -1, -1):
        cs = net.connections.get((edges[i], edges[i + 1]), [])
        if not cs:
            chosen[i] = car[i][0]
            continue
        want = net.lanes[chosen[i + 1]].index
        best = min(cs, key=lambda c: (abs(net.lanes[c[1]].index - want), net.lanes[c[0]].index))
        chosen[i], vias[i] = best[0], best[2]
    parts = []
    for i in range(n):
        parts.append(net.lanes[chosen[i]].shape)
        parts += [net.lanes[v].shape for v in vias[i]]
    return _cat(parts)


class PathFrame:
    """Arc length s and signed lateral offset d (left +) along a polyline."""

    def __init__(self, line: np.ndarray):
        self.line = line
        self.a, self.b = line[:-1], line[1:]
        self.seg = self.b - self.a
        self.len = np.hypot(self.seg[:, 0], self.seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.len)])
        self.tan = self.seg / self.len[:, None]

    def project(self, p: np.ndarray):
        """(s, d, tangent angle) of points p (m, 2)."""
        rel = p[:, None, :] - self.a[None, :, :]
        t = np.clip((rel * self.tan[None]).sum(-1), 0.0, self.len[None])
        foot = self.a[None] + t[..., None] * self.tan[None]
        dist = np.hypot(*(p[:, None, :] - foot).transpose(2, 0, 1))
        k = np.argmin(dist, axis=1)
        idx = np.arange(len(p))
        tan = self.tan[k]
        r = p - foot[idx, k]
        d = tan[:, 0] * r[:, 1] - tan[:, 1] * r[:, 0]
        return self.cum[k] + t[idx, k], d, np.arctan2(tan[:, 1], tan[:, 0])

    def first_crossing(self, p0: np.ndarray, p1: np.ndarray, s_min: float):
        """First (by path arc) intersection of segment p0-p1 with the path at s >= s_min:
        (s on the path, fraction along p0-p1, path tangent angle) or None."""
        r = p1 - p0
        denom = self.seg[:, 0] * r[1] - self.seg[:, 1] * r[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = p0 - self.a
            t = (q[:, 0] * r[1] - q[:, 1] * r[0]) / denom  # along path segment
            w = (q[:, 0] * self.seg[:, 1] - q[:, 1] * self.seg[:, 0]) / denom  # along p0-p1
        ok = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (w >= 0) & (w <= 1)
        s = self.cum[:-1] + t * self.len
        ok &= s >= s_min
        if not ok.any():
            return None
        k = np.flatnonzero(ok)[np.argmin(s[ok])]
        return s[k], w[k], math.atan2(self.tan[k, 1], self.tan[k, 0])


def _angle(a, b):
    """Absolute difference of angles (rad), in [0, pi]."""
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


# --------------------------------------------------------------------------------------- the events
def _runs_first(steps: np.ndarray) -> np.ndarray:
    """First step of each run of consecutive steps (sorted unique steps)."""
    if len(steps) == 0:
        return steps
    return steps[np.concatenate([[True], np.diff(steps) > 1])]


def _crossing_ttc(frame: PathFrame, s_front, v_e, ego_len, ego_w, c, u, la, wa, va):
    """SSM-style crossing TTC of one foe (docs: crossing / merging), or None."""
    front = c + u * la / 2
    back_reach = la + ego_w / 2
    p0, p1 = front - u * back_reach, front + u * (SSM_RANGE_M + 40.0)
    hit = frame.first_crossing(p0, p1, s_front - (ego_len + wa / 2))
    if hit is None:
        return None
    s_c, w, tang = hit
    ang = math.degrees(_angle(math.atan2(u[1], u[0]), tang))
    if ang < CROSS_MIN_DEG or ang > 180.0 - CROSS_MIN_DEG:
        return None
    ego_entry = (s_c - s_front) - wa / 2
    ego_exit = ego_entry + wa + ego_len
    a_entry = (w * np.hypot(*(p1 - p0)) - back_reach) - ego_w / 2
    a_exit = a_entry + ego_w + la

    def times(entry, exit_, v):
        te = 0.0 if entry <= 0 else (entry / v if v > 1e-9 else math.inf)
        tx = 0.0 if exit_ <= 0 else (exit_ / v if v > 1e-9 else math.inf)
        return te, tx

    te_e, tx_e = times(ego_entry, ego_exit, v_e)
    te_a, tx_a = times(a_entry, a_exit, va)
    if ego_entry <= 0 and a_entry <= 0:
        return None
    if te_e >= te_a:  # ego is the follower
        f_entry, f_v, f_t, leader_exit = ego_entry, v_e, te_e, tx_a
    else:
        f_entry, f_v, f_t, leader_exit = a_entry, va, te_a, tx_e
    if not math.isfinite(f_t) or f_entry <= 0 or f_t >= leader_exit:
        return None
    return f_entry / f_v


@dataclass(frozen=True)
class Recomputed:
    values: dict[str, bool]
    details: dict[str, str]


def recompute(
    trace: pd.DataFrame,
    ref: pd.DataFrame | None,
    net_path: str,
    edges: tuple[str, ...],
    snap_m: float | None = SNAP_M,
) -> Recomputed:
    net = load_net(net_path)
    surface, eroded = road_surface(net_path, snap_m)
    ego = trace[trace.id == "ego"].sort_values("step").reset_index(drop=True)
    ag = trace[trace.id != "ego"].reset_index(drop=True)
    val, det = {}, {}

    eu = np.column_stack([np.cos(ego.heading), np.sin(ego.heading)])
    ec = ego[["x", "y"]].to_numpy()
    ebox = shapely.polygons(_box_corners(ec, eu, ego.length.to_numpy(), ego.width.to_numpy()))
    rear = ego[["rear_x", "rear_y"]].to_numpy()
    centre_err = np.hypot(*(ec - (rear + eu * EGO_CENTRE_AHEAD_M)).T).max() if len(ego) else 0.0
    det["_centre_check"] = f"max |centre - (rear + 1.4 m)| = {centre_err:.3f} m"

    # kerb
    inside = shapely.contains(eroded, ebox)
    kerb_steps = ego.step.to_numpy()[~inside]
    val["collision_kerb"] = bool(len(kerb_steps))
    if len(kerb_steps):
        worst = 0.0
        for b in ebox[~inside][:50]:
            outside = b.difference(surface)
            if outside.is_empty:
                worst = max(worst, 0.0)
                continue
            x0, y0, x1, y1 = outside.bounds
            gx, gy = np.meshgrid(np.arange(x0, x1 + 0.02, 0.02), np.arange(y0, y1 + 0.02, 0.02))
            pts = shapely.points(gx.ravel(), gy.ravel())
            pts = pts[shapely.contains(outside, pts)]
            if len(pts):
                worst = max(worst, float(shapely.distance(surface, pts).max()))
        first = ebox[~inside][0]
        c0 = -float(shapely.distance(surface, shapely.points(shapely.get_coordinates(first))).max())
        c0 = c0 if c0 < 0 else float(shapely.distance(surface.boundary, first))
        det["collision_kerb"] = (
            f"first step {kerb_steps[0]} (clearance ~{c0:.3f} m), {len(kerb_steps)} steps, worst depth {worst:.3f} m"
        )
    else:
        det["collision_kerb"] = f"min clearance {float(shapely.distance(surface.boundary, ebox).min()):.3f} m"

    # agents
    step_to_i = {s: i for i, s in enumerate(ego.step)}
    ag = ag[ag.step.isin(step_to_i)].reset_index(drop=True)
    ei = ag.step.map(step_to_i).to_numpy()
    au = np.column_stack([np.cos(ag.heading), np.sin(ag.heading)])
    ac = ag[["x", "y"]].to_numpy()
    abox = (
        shapely.polygons(_box_corners(ac, au, ag.length.to_numpy(), ag.width.to_numpy())) if len(ag) else np.array([])
    )
    dist = shapely.distance(ebox[ei], abox) if len(ag) else np.array([])
    static_ids = set(ag.groupby("id").speed.max().loc[lambda s: s < STATIC_SPEED_MPS].index)
    is_static = ag.id.isin(static_ids).to_numpy()
    hit = dist < COLLISION_M
    val["collision_agent"] = bool((hit & ~is_static).any())
    val["collision_static"] = bool((hit & is_static).any())
    det["collision_agent"] = f"min clearance {dist[~is_static].min():.3f} m" if (~is_static).any() else "no agents"
    det["collision_static"] = f"min clearance {dist[is_static].min():.3f} m" if is_static.any() else "no static"
    val["collision"] = val["collision_agent"] or val["collision_static"] or val["collision_kerb"]

    # at fault (nuPlan)
    contacts = []
    for aid, g in ag[hit].groupby("id"):
        for st in _runs_first(np.sort(g.step.unique())):
            r = g[g.step == st].iloc[0]
            e = ego.iloc[step_to_i[st]]
            ue = np.array([math.cos(e.heading), math.sin(e.heading)])
            to_a = np.array([r.x - e.rear_x, r.y - e.rear_y])
            off = math.degrees(math.acos(np.clip(ue @ to_a / max(np.hypot(*to_a), 1e-9), -1, 1)))
            corners = _box_corners(np.array([[e.x, e.y]]), ue[None], e.length, e.width)[0]
            front_edge = LineString([corners[0], corners[3]])
            ua = np.array([[math.cos(r.heading), math.sin(r.heading)]])
            abx = Polygon(_box_corners(np.array([[r.x, r.y]]), ua, r.length, r.width)[0])
            if e.speed <= STOPPED_MPS:
                kind = "stopped_ego"
            elif r.speed <= STOPPED_MPS:
                kind = "stopped_track"
            elif off > REAR_ANGLE_DEG:
                kind = "active_rear"
            elif front_edge.distance(abx) < COLLISION_M:
                kind = "active_front"
            else:
                kind = "active_lateral"
            contacts.append(f"{aid}@{st}:{kind}")
    at_fault = [c for c in contacts if c.rsplit(":", 1)[1] in ("stopped_track", "active_front", "active_lateral")]
    val["collision_at_fault"] = bool(at_fault) or val["collision_kerb"]
    det["collision_at_fault"] = "; ".join(contacts) or "no contact"

    # discomfort braking
    jerk = ego.jerk.to_numpy()
    val["discomfort_braking"] = bool(np.nanmin(jerk, initial=np.inf) < JERK_MPS3)
    det["discomfort_braking"] = f"min jerk {np.nanmin(jerk, initial=np.inf):.2f}"

    # off route
    lines = route_lane_lines(net, edges)
    dev = shapely.distance(lines, shapely.points(rear))
    val["off_route"] = bool((dev > OFF_ROUTE_M).any())
    det["off_route"] = f"max deviation {dev.max():.2f} m"

    # passiveness
    frame = PathFrame(route_centre_line(net, edges))
    if ref is not None and len(ref):
        rt = np.round(ref.time.to_numpy(), 3)
        et = np.round(ego.time.to_numpy(), 3)
        common, ie, ir = np.intersect1d(et, rt, return_indices=True)
        s_e = frame.project(rear[ie])[0]
        s_r = frame.project(ref[["x", "y"]].to_numpy()[ir])[0]
        deficit = ref.v.to_numpy()[ir] - ego.speed.to_numpy()[ie]
        behind = s_e < s_r
        val["passiveness"] = bool((behind & (deficit > PASSIVE_MPS)).any())
        det["passiveness"] = f"max deficit while behind {deficit[behind].max() if behind.any() else float('nan'):.2f}"
    else:
        val["passiveness"] = False
        det["passiveness"] = "no reference"

    # close call
    min_d = float(dist.min()) if len(dist) else math.inf
    veh = ag.kind.isin(VEHICLE_KINDS).to_numpy()
    if len(ag):
        near = veh & (np.hypot(*(ac - ec[ei]).T) <= SSM_RANGE_M)
    else:
        near = np.zeros(0, bool)
    min_ttc, min_tgap, ttc_at = math.inf, math.inf, ""
    e_s, e_d, e_tan = frame.project(ec)
    efront = ec + eu * ego.length.to_numpy()[:, None] / 2
    ef_s = frame.project(efront)[0]
    ecor = _box_corners(ec, eu, ego.length.to_numpy(), ego.width.to_numpy())
    ecor_d = frame.project(ecor.reshape(-1, 2))[1].reshape(-1, 4)
    idx = np.flatnonzero(near)
    if len(idx):
        acor = _box_corners(ac[idx], au[idx], ag.length.to_numpy()[idx], ag.width.to_numpy()[idx])
        s4, d4, _ = frame.project(acor.reshape(-1, 2))
        s4, d4 = s4.reshape(-1, 4), d4.reshape(-1, 4)
        _, _, a_tan = frame.project(ac[idx])
    best_gap: dict[int, tuple[float, float]] = {}
    for j, k in enumerate(idx):
        i = ei[k]
        v_e = float(ego.speed.iloc[i])
        lo, hi = ecor_d[i].min() - FOLLOW_LAT_MARGIN_M, ecor_d[i].max() + FOLLOW_LAT_MARGIN_M
        overlap = d4[j].max() >= lo and d4[j].min() <= hi
        dth = float(_angle(ag.heading.iloc[k], a_tan[j]))
        g = s4[j].min() - ef_s[i]
        va = float(ag.speed.iloc[k])
        if overlap and g >= 0 and math.degrees(dth) <= FOLLOW_MAX_DEG:
            den = v_e - va * math.cos(dth)
            if den > 0 and g / den < min_ttc:
                min_ttc, ttc_at = g / den, f"following {ag.id.iloc[k]} step {ego.step.iloc[i]}"
            if v_e > TGAP_MIN_SPEED and (i not in best_gap or g < best_gap[i][0]):
                best_gap[i] = (g, g / v_e)
            continue
        if overlap and g >= 0 and math.degrees(dth) >= 180 - FOLLOW_MAX_DEG:
            continue  # oncoming in the path: no encounter
        ttc = _crossing_ttc(
            frame,
            ef_s[i],
            v_e,
            float(ego.length.iloc[i]),
            float(ego.width.iloc[i]),
            ac[k],
            au[k],
            float(ag.length.iloc[k]),
            float(ag.width.iloc[k]),
            va,
        )
        if ttc is not None and ttc < min_ttc:
            min_ttc, ttc_at = ttc, f"crossing {ag.id.iloc[k]} step {ego.step.iloc[i]}"
    if best_gap:
        min_tgap = min(t for _, t in best_gap.values())
    val["close_call"] = (not val["collision"]) and (min_d < CLOSE_M or min_ttc < TTC_S or min_tgap < HEADWAY_S)
    det["close_call"] = f"min distance {min_d:.3f} m, min TTC {min_ttc:.2f} s [{ttc_at}], min TGAP {min_tgap:.2f} s"
    return Recomputed(val, det)


# ------------------------------------------------------------------------------------ results folder
def _scenario_routes(scenario_file: Path, seeds_override) -> tuple[Path, list[tuple[str, ...] | None]]:
    """(network path, route per scene index) from a scenario TOML: scenes = ego entries x seeds."""
    raw = tomllib.loads(scenario_file.read_text())
    seeds = seeds_override if seeds_override is not None else raw["seeds"]
    routes: list[tuple[str, ...] | None] = []
    for ego in raw["ego"]:
        for _ in seeds:
            routes.append(tuple(ego["route"]) if ego.get("route") else None)
    return (scenario_file.parent / raw["network"]).resolve(), routes


def _via_junction_routes(scenario_file: Path, seeds_override) -> list[tuple[str, ...]]:
    from dataclasses import replace

    from sncosim.scenario import expand_scenes, load_scenario  # route drawing only

    sc = load_scenario(scenario_file)
    if seeds_override is not None:
        sc = replace(sc, seeds=tuple(seeds_override))
    return [s.ego_route for s in expand_scenes(sc)]


def read_trace(path: Path) -> pd.DataFrame:
    """A trace file as docs/results.md "Storage" describes it: positions are float32 offsets from
    the ``origin`` in the file's ``sncosim`` key-value metadata (absent: absolute, float64)."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    meta = json.loads((table.schema.metadata or {}).get(b"sncosim", b"{}"))
    df = table.to_pandas()
    x0, y0 = meta.get("origin", (0.0, 0.0))
    for col in df.columns:
        if df[col].dtype == np.float32:
            df[col] = df[col].astype(np.float64)
    for cols, o in ((("x", "rear_x", "stop_x0", "stop_x1"), x0), (("y", "rear_y", "stop_y0", "stop_y1"), y0)):
        for col in cols:
            if col in df:
                df[col] += o
    return df


def audit(folder: Path, root: Path, show: int = 3, snap_m: float | None = SNAP_M) -> dict:
    folder = folder.resolve()
    man = json.loads((folder / "manifest.json").read_text())
    seeds = man["matrix"].get("as_written", {}).get("seeds")
    df = pd.read_parquet(folder / "results.parquet")
    df = df[df.status == "ok"].reset_index(drop=True)
    scen: dict[str, tuple[Path, list]] = {}
    for name, f in man["matrix"]["scenario_files"].items():
        p = Path(f) if Path(f).is_absolute() else (root / f)
        net, routes = _scenario_routes(p.resolve(), seeds)
        if any(r is None for r in routes):
            routes = _via_junction_routes(p.resolve(), seeds)
        scen[name] = (net, routes)
    rows = []
    for r in df.itertuples(index=False):
        net, routes = scen[r.scenario]
        trace = read_trace(folder / r.trace)
        ref_path = folder / "reference" / r.scenario / f"{int(r.scene):03d}.parquet"
        ref = pd.read_parquet(ref_path) if ref_path.exists() else None
        rec = recompute(trace, ref, str(net), routes[int(r.scene)], snap_m)
        row = {"scene_id": r.scene_id, "planner": r.planner, "model": r.model, "centre": rec.details["_centre_check"]}
        for e in EVENTS:
            row[f"{e}__ours"] = rec.values[e]
            row[f"{e}__theirs"] = bool(getattr(r, e))
            row[f"{e}__ours_detail"] = rec.details.get(e, "")
            row[f"{e}__theirs_detail"] = str(getattr(r, f"{e}_detail"))
        rows.append(row)
    out = pd.DataFrame(rows)
    summary = {"rows": len(out), "events": {}}
    print(f"{folder}: {len(out)} ok rows")
    print(f"{'event':<20} {'compared':>8} {'agree':>6} {'disagree':>8}   ours/theirs positives")
    all_ok = np.ones(len(out), bool)
    for e in EVENTS:
        agree = (out[f"{e}__ours"] == out[f"{e}__theirs"]).to_numpy()
        all_ok &= agree
        summary["events"][e] = {
            "compared": len(out),
            "agree": int(agree.sum()),
            "disagree": int((~agree).sum()),
            "ours": int(out[f"{e}__ours"].sum()),
            "theirs": int(out[f"{e}__theirs"].sum()),
        }
        pos = f"{out[f'{e}__ours'].sum()}/{out[f'{e}__theirs'].sum()}"
        print(f"{e:<20} {len(out):>8} {agree.sum():>6} {(~agree).sum():>8}   {pos}")
        for _, d in out[~agree].head(show).iterrows():
            print(
                f"    {d.scene_id} {d.planner}{' ' + d.model if d.model else ''}: ours={d[e + '__ours']} "
                f"({d[e + '__ours_detail']}) | results={d[e + '__theirs']} ({d[e + '__theirs_detail']})"
            )
    share = float(all_ok.mean()) if len(out) else float("nan")
    summary["all_events_agree"] = int(all_ok.sum())
    summary["share"] = share
    print(f"rows on which every event agrees: {all_ok.sum()}/{len(out)} = {100 * share:.1f} %")
    bad = out.centre.str.extract(r"= ([0-9.]+)")[0].astype(float)
    print(f"ego box centre vs rear axle + 1.4 m: max {bad.max():.3f} m over all traces")
    return {"summary": summary, "rows": out}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--root", type=Path, default=Path.cwd(), help="working directory of the run (scenario paths)")
    ap.add_argument("--show", type=int, default=3, help="disagreements shown per event")
    ap.add_argument("--json", type=Path, help="write the per-row comparison here (JSON lines)")
    ap.add_argument(
        "--float-union",
        action="store_true",
        help="build the road surface as a plain float union (reproduces its zero-width seams between lanes)",
    )
    a = ap.parse_args(argv)
    res = audit(a.folder, a.root, a.show, None if a.float_union else SNAP_M)
    if a.json:
        res["rows"].to_json(a.json, orient="records", lines=True)
    return 0 if res["summary"]["share"] >= 0.99 else 1


if __name__ == "__main__":
    sys.exit(main())
