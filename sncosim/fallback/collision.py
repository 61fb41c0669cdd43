"""Collision likelihood: ego boxes against predicted agent boxes, and longitudinal safety.

Everything is vectorised over candidates × time × agent modes: agent modes that never come
near the candidates' envelope are dropped, a bounding-circle prefilter keeps only near pairs,
which then get the separating-axis test (``geometry.boxes_overlap``).
Along the trajectory, the leader in the ego's path at each state (an agent ahead inside the
ego's corridor, bent by the ego's curvature) gives the bumper gap for the RSS safe distance;
time-to-collision (gap / closing speed) and time headway (gap / ego speed) are the close-call
metric's (SUMO SSM's) following encounters only: a vehicle within 45 deg of the ego's heading in
the band of half widths + 0.2 m, headway above 0.5 m/s (sncosim.metrics.footprints). State 0 (now) is
not checked (no plan can change it); being run into from behind by a same-direction agent is not
the ego's fault (nuPlan's at-fault rule) and does not count, nor is a pedestrian walking into the
ego at rest, nor is a vehicle behind the ego in its path now ever its leader (a constant-speed
forecast drives a car closing in from behind through the ego and out in front: s33); a vehicle
driving into the ego at rest counts (s28: a stop inside a turning bus's sweep is
no refuge), and so does creeping at rest speed closer to an agent that stands still; TTC is
only defined while the ego moves; a longitudinal metric fails only where it is both
below its threshold and worse than at state 0, so a plan that resolves a cut-in passes. An agent
that cuts in (it was beside the ego now and moves sideways into its path by itself) is judged from
its gap now measured along the ego's heading (s29): entering the corridor 6 m ahead it broke the RSS
distance and the headway against no value at all, and only maximum braking passed. The ego's own
move into a short gap is judged from state 0 as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.fallback.limits import PAPER_CLOSE_CALL_M, PAPER_HEADWAY_S, PAPER_TTC_S, PLAN_RSS, RssParams
from sncosim.fallback.prediction import AgentForecast
from sncosim.geometry import boxes_overlap, wrap_angle
from sncosim.metrics.footprints import (
    FOLLOW_MAX_HEADING_DIFF_RAD,
    HEADWAY_MIN_SPEED_MPS,
    LEADER_LATERAL_MARGIN_M,
    MIN_CLOSING_SPEED_MPS,
)
from sncosim.types import KAPPA, THETA, A, V, VehicleParams, X, Y

CAUSES = ("collision_agent", "collision_static", "unsafe_distance", "ttc", "headway")
CORRIDOR_MARGIN_M = 0.3  # m added to the half widths when deciding "in the ego's path" (RSS)
LEADER_RANGE_M = 80.0  # m, agents further ahead are not leaders
SAME_DIRECTION_COS = 0.5  # |heading difference| < 60 deg: a leader for RSS
MIN_SPEED = 0.1  # m/s, below this the ego is at rest (no TTC; a pedestrian walking into it does not count)
# Creeping is not rest (s24): exempting every state below MIN_SPEED let speed keeping creep the ego at
# 0.01-0.09 m/s into the stopped car ahead over seconds (10 of ml+fallback's 16 collisions in the
# held-out evaluation, s23, all typed stopped_ego by nuPlan's rule and counted by the paper's). A
# state at rest is box-checked (the same margin) against agents that stand still (< MIN_SPEED) and
# moving vehicles (s28), and a contact counts where the ego and the agent have come closer than they
# are now (centre distance, by more than STILL_M): holding still next to a standing car, or backing
# off, is never the ego's collision; a vehicle driving into the standing ego is.
STILL_M = 1e-3  # m of approach below which a state at rest has not come closer
# TTC and headway are the close-call metric's (sncosim.metrics.footprints.agent_encounters, SUMO's
# SSM device): a FOLLOWING encounter is a vehicle ahead heading within 45 deg of the ego, inside
# the band of half widths + 0.2 m; TTC = gap / closing speed, headway = gap / v_ego above 0.5 m/s.
FOLLOW_COS = math.cos(FOLLOW_MAX_HEADING_DIFF_RAD)


@dataclass(frozen=True)
class CollisionConfig:
    """Thresholds of the collision-likelihood checks."""

    margin: float = PAPER_CLOSE_CALL_M  # m, boxes closer than this count as colliding
    ttc_s: float = PAPER_TTC_S
    headway_s: float = PAPER_HEADWAY_S
    rss: RssParams = PLAN_RSS


def rss_safe_distance(v_rear, v_front, params: RssParams, accel_rear=None):
    """RSS minimum bumper gap (m): [v_r ρ + ½ a ρ² + (v_r + ρ a)²/(2 b_min) − v_f²/(2 b_max)]₊.

    ``accel_rear`` (m/s²) replaces ``params.max_accel_response`` when given (the plan's own
    acceleration, floored at 0).
    """
    a = params.max_accel_response if accel_rear is None else np.maximum(accel_rear, 0.0)
    rho = params.response_time
    v_r = np.maximum(v_rear, 0.0)
    v_f = np.maximum(v_front, 0.0)
    d = v_r * rho + 0.5 * a * rho**2 + (v_r + rho * a) ** 2 / (2 * params.min_brake_rear) - v_f**2 / (
        2 * params.max_brake_front
    )
    return np.maximum(d, 0.0)


BOX_REACH_PAD_M = 0.01  # m added to a box contact's reach in the mode prefilter (float32 distances below)
HEADING_PAD_RAD = 1e-6  # rad of slack in the heading prefilter (the checks compare cosines)


def _heading_compatible(agent_theta: np.ndarray, ego_theta: np.ndarray) -> np.ndarray:
    """(M,) True where an agent mode's heading (M, T) comes within 60 deg (SAME_DIRECTION_COS) of the
    heading of some ego state (N, T) at the same time: by the triangle inequality against candidate 0's
    heading widened by the candidates' spread at that time, a superset of the exact (N, T, M) test."""
    ref = ego_theta[0]
    spread = np.abs(wrap_angle(ego_theta - ref)).max(0)  # (T,)
    limit = math.acos(SAME_DIRECTION_COS) + spread + HEADING_PAD_RAD
    # |wrapped difference| < limit (<= pi) implies cos(difference) > cos(limit): the cosine alone, one
    # transcendental instead of three, with 1e-6 of slack (still a superset)
    bound = np.where(limit < np.pi, np.cos(np.minimum(limit, np.pi)) - 1e-6, -np.inf)
    return (np.cos(agent_theta - ref) > bound).any(1)


def _ego_centres(states: np.ndarray, vehicle: VehicleParams):
    off = vehicle.center_from_rear_axle
    th = states[..., THETA]
    return states[..., X] + off * np.cos(th), states[..., Y] + off * np.sin(th), th


def collision_failures(
    states: np.ndarray, vehicle: VehicleParams, pred: AgentForecast, config: CollisionConfig = CollisionConfig(),
    *, prefilter: bool = True,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Masks (N,) for each cause in CAUSES, and the first colliding state index (N,) (T if none).

    ``states`` (N, T, 7) ego trajectories; ``pred`` must have at least T states at the same dt.
    ``prefilter`` False keeps every agent mode within reach (the same answer, slower: the reference
    tests/test_fallback_fast.py compares against).
    """
    s = states if states.ndim == 3 else states[None]
    n, t = s.shape[:2]
    out = {c: np.zeros(n, bool) for c in CAUSES}
    first = np.full(n, t)
    m = len(pred.agent_ids)
    if m == 0:
        return out, first
    ex, ey, eth = _ego_centres(s, vehicle)
    r_e = 0.5 * np.hypot(vehicle.length, vehicle.width)
    r_a = 0.5 * np.hypot(pred.length, pred.width)
    # broad phase: agent modes that come within reach of the candidates' envelope at some state
    lo_x, hi_x, lo_y, hi_y = ex.min(0), ex.max(0), ey.min(0), ey.max(0)  # (T,)
    px, py = pred.x[:, :t], pred.y[:, :t]
    bx = np.maximum(np.maximum(lo_x - px, px - hi_x), 0.0)
    by = np.maximum(np.maximum(lo_y - py, py - hi_y), 0.0)
    v_max, va_max = float(s[..., V].max()), float(pred.v[:, :t].max())
    # the furthest bumper gap at which a longitudinal metric can still fail
    fail_gap = max(config.headway_s * v_max, config.ttc_s * (v_max + va_max),
                   float(rss_safe_distance(v_max, 0.0, config.rss, accel_rear=float(s[..., A].max()))))
    long_range = min(LEADER_RANGE_M, fail_gap + vehicle.length + float(pred.length.max()))
    reach = max(long_range, float(r_e + r_a.max() + config.margin))
    b2 = bx * bx + by * by
    keep_m = (b2 < reach**2).any(1)
    # of those, only the modes that can matter: near enough for a box contact, or a non-pedestrian
    # heading within 60 deg of some ego state (RSS, TTC and headway read no other; the corridor below
    # runs on these only); the others' triples would change no output
    if prefilter:
        box_m = (b2 < (r_e + r_a[:, None] + config.margin + BOX_REACH_PAD_M) ** 2).any(1)
        lon_m = ~pred.pedestrian & _heading_compatible(pred.theta[:, :t], eth)
        keep_m &= box_m | lon_m
    if not keep_m.any():
        return out, first
    sel = np.flatnonzero(keep_m)
    corridor = np.flatnonzero(lon_m[sel]) if prefilter else np.arange(len(sel))  # into sel
    r_a = r_a[sel]
    ax, ay, ath = px[sel], py[sel], pred.theta[sel, :t]
    p_len, p_wid, p_v = pred.length[sel], pred.width[sel], pred.v[sel, :t]
    p_static, p_ped = pred.static[sel], pred.pedestrian[sel]
    # (N, T, M) arrays in float32, relative to the ego's position now (mm precision, half the memory)
    ox, oy = ex[0, 0], ey[0, 0]
    f4 = np.float32
    dx = (ax - ox).T.astype(f4)[None] - (ex - ox).astype(f4)[..., None]
    dy = (ay - oy).T.astype(f4)[None] - (ey - oy).astype(f4)[..., None]
    d2 = dx * dx + dy * dy
    near = d2 < (r_e + r_a + config.margin) ** 2
    near[:, 0, :] = False
    # at rest a moving pedestrian walking into the ego needs no SAT (the ego cannot avoid it); a vehicle
    # is checked at rest too: one that stands still (creeping into it is the ego's doing), and a moving
    # one (s28): a stop inside a turning bus's sweep is no refuge, though the bus is at fault there
    moving = s[..., V] >= MIN_SPEED  # (N, T)
    near &= moving[..., None] | ((p_v < MIN_SPEED) | ~p_ped[:, None]).T[None]
    ni, ti, mi = np.nonzero(near)
    if len(ni):
        hit = boxes_overlap(
            ex[ni, ti], ey[ni, ti], eth[ni, ti], 0.5 * vehicle.length, 0.5 * vehicle.width,
            ax[mi, ti], ay[mi, ti], ath[mi, ti], 0.5 * p_len[mi], 0.5 * p_wid[mi], config.margin,
        )
        rest = ~moving[ni, ti]
        if rest.any():  # at rest: only where the ego has come closer than it is now
            hit &= ~rest | (np.sqrt(d2[ni, ti, mi]) < np.sqrt(d2[ni, 0, mi]) - STILL_M)
        # not at fault (nuPlan's convention): a same-direction agent whose centre is behind the ego's
        # runs into the ego's rear; the ego cannot avoid it by braking, so it does not count
        # (classified at the pair's first contact: CTRV drives such a follower on through the ego); at
        # rest only the contacts where the ego and the agent came closer are kept above
        ni, ti, mi = ni[hit], ti[hit], mi[hit]
        if len(ni):
            rel_lon = dx[ni, ti, mi] * np.cos(eth[ni, ti]) + dy[ni, ti, mi] * np.sin(eth[ni, ti])
            rear = (rel_lon < 0) & (np.cos(ath[mi, ti] - eth[ni, ti]) > SAME_DIRECTION_COS)
            if rear.any():
                rear &= _follower_closed_in(ex, ey, eth, ax, ay, ath, vehicle.width, p_wid, ni, ti, mi)
            pair = ni * len(sel) + mi
            order = np.lexsort((ti, pair))
            first_of_pair = np.ones(len(order), bool)
            first_of_pair[1:] = pair[order][1:] != pair[order][:-1]
            rear_pair = pair[order][first_of_pair & rear[order]]
            if len(rear_pair):
                is_rear = np.zeros(n * len(sel), bool)  # by pair id
                is_rear[rear_pair] = True
                keep = ~is_rear[pair]
                ni, ti, mi = ni[keep], ti[keep], mi[keep]
        st = p_static[mi]
        out["collision_static"][ni[st]] = True
        out["collision_agent"][ni[~st]] = True
        np.minimum.at(first, ni, ti)

    # ---- longitudinal: leader in the ego's (curved) corridor at every state; the corridor test
    # runs on every (candidate, state, agent) triple, the metrics only on the triples inside it
    if len(corridor) < len(sel):
        dx, dy, d2 = dx[..., corridor], dy[..., corridor], d2[..., corridor]
        r_a, ath, p_len, p_wid, p_v, p_ped, ax, ay = (a[corridor] for a in (r_a, ath, p_len, p_wid, p_v, p_ped, ax, ay))
    c, sn = np.cos(eth).astype(f4)[..., None], np.sin(eth).astype(f4)[..., None]
    lon = dx * c + dy * sn
    lat = -dx * sn + dy * c - (0.5 * s[..., KAPPA]).astype(f4)[..., None] * lon * lon
    coarse = 0.5 * vehicle.width + r_a + CORRIDOR_MARGIN_M  # r_a bounds the agent's lateral extent
    ni, ti, mi = np.nonzero((lon > 0) & (d2 < long_range**2) & (np.abs(lat) < coarse))
    lon, lat = lon[ni, ti, mi].astype(float), lat[ni, ti, mi].astype(float)
    dth = ath[mi, ti] - eth[ni, ti]
    cd, sd = np.cos(dth), np.abs(np.sin(dth))
    acd = np.abs(cd)
    ext_lon = 0.5 * p_len[mi] * acd + 0.5 * p_wid[mi] * sd
    ext_lat = 0.5 * p_len[mi] * sd + 0.5 * p_wid[mi] * acd
    keep = np.abs(lat) < 0.5 * vehicle.width + ext_lat + CORRIDOR_MARGIN_M
    # a follower in the ego's path now gets ahead of it only by driving through it (a constant-speed
    # forecast of a car closing in from behind, s33): it is never the ego's leader
    keep &= ~_follower_now(dx, dy, eth, ath, p_len, p_wid, p_ped, vehicle)[mi]
    ni, ti, mi = ni[keep], ti[keep], mi[keep]
    gap = np.maximum(lon[keep] - 0.5 * vehicle.length - ext_lon[keep], 0.0)
    cd, lat, ext_lat = cd[keep], lat[keep], ext_lat[keep]
    v_e = s[ni, ti, V]
    v_lon = p_v[mi, ti] * cd  # agent speed along the ego heading
    # the close-call metric's FOLLOWING encounters (SSM): TTC and headway are measured on them only;
    # oncoming and crossing agents are the box check's (and right_of_way's), as SSM has no oncoming TTC
    follow = ((cd > FOLLOW_COS) & ~p_ped[mi]
              & (np.abs(lat) < 0.5 * vehicle.width + ext_lat + LEADER_LATERAL_MARGIN_M))
    ttc_tr, hw_tr = _ttc_headway(gap, v_e, v_lon, follow)
    ttc = np.full((n, t), np.inf)
    np.minimum.at(ttc, (ni, ti), ttc_tr)
    headway = np.full((n, t), np.inf)
    np.minimum.at(headway, (ni, ti), hw_tr)
    # RSS: the nearest same-direction (60 deg) vehicle in the wider corridor, and its speed
    same = (cd > SAME_DIRECTION_COS) & ~p_ped[mi]
    g = np.full((n, t), np.inf)
    np.minimum.at(g, (ni[same], ti[same]), gap[same])
    vf = np.zeros((n, t))
    is_lead = same.copy()
    is_lead[same] = gap[same] <= g[ni[same], ti[same]]
    vf[ni[is_lead], ti[is_lead]] = v_lon[is_lead]
    has = np.isfinite(g)
    v = s[..., V]
    dmin = rss_safe_distance(v, vf, config.rss, accel_rear=s[..., A])
    deficit = np.where(has, dmin - np.where(has, g, 0.0), -np.inf)
    # each relation is judged against how it starts: state 0 for an agent in the corridor now; for one
    # that cuts in (it moves sideways into the ego's path by itself, s29) its gap now, measured along
    # the ego's heading as if it were in line already
    b_ttc, b_hw, b_def = _cut_in_baselines(s, vehicle, dx, dy, ath, p_len, p_wid, p_v, p_ped, config)
    cut_in = _cuts_in(ex, ey, eth, ax, ay, vehicle.width, p_wid, ni, ti, mi)
    late = ti > 0
    tol = 1e-6
    base_ttc = np.where(cut_in, b_ttc[mi], ttc[ni, 0])
    base_hw = np.where(cut_in, b_hw[mi], headway[ni, 0])
    out["ttc"][ni[late & (ttc_tr < config.ttc_s) & (ttc_tr < base_ttc - tol)]] = True
    out["headway"][ni[late & (hw_tr < config.headway_s) & (hw_tr < base_hw - tol)]] = True
    lead = is_lead & late
    base_def = np.where(cut_in[lead], b_def[mi[lead]], deficit[ni[lead], 0])
    d_lead = deficit[ni[lead], ti[lead]]
    out["unsafe_distance"][ni[lead][(d_lead > 0) & (d_lead > base_def + tol)]] = True
    return out, first


def _follower_now(dx, dy, eth, ath, p_len, p_wid, p_ped, vehicle: VehicleParams) -> np.ndarray:
    """(M,) True for a vehicle mode that is behind the ego now (centre behind the ego's centre),
    heading within 60 deg of it and inside its RSS corridor (half widths + CORRIDOR_MARGIN_M).
    ``dx``, ``dy`` (N, T, M) agent minus ego centres; state 0 is now, the same for every candidate."""
    c, s = math.cos(float(eth[0, 0])), math.sin(float(eth[0, 0]))
    lon = dx[0, 0].astype(float) * c + dy[0, 0].astype(float) * s
    lat = -dx[0, 0].astype(float) * s + dy[0, 0].astype(float) * c
    dth = ath[:, 0] - float(eth[0, 0])
    ext_lat = 0.5 * p_len * np.abs(np.sin(dth)) + 0.5 * p_wid * np.abs(np.cos(dth))
    return ((lon < 0) & (np.cos(dth) > SAME_DIRECTION_COS) & ~p_ped
            & (np.abs(lat) < 0.5 * vehicle.width + ext_lat + CORRIDOR_MARGIN_M))


def _ttc_headway(gap, v_ego, v_lon, follow):
    """TTC (s) and time headway (s) of following encounters (``follow``), element-wise; inf elsewhere.
    TTC is gap / closing speed while the ego moves (> MIN_SPEED) and closes in; headway gap / v_ego
    above HEADWAY_MIN_SPEED_MPS (the close-call metric's SSM conventions)."""
    closing = v_ego - v_lon
    ttc_ok = follow & (v_ego > MIN_SPEED) & (closing > MIN_CLOSING_SPEED_MPS)
    ttc = np.where(ttc_ok, gap / np.where(ttc_ok, closing, 1.0), np.inf)
    headway = np.where(follow & (v_ego > HEADWAY_MIN_SPEED_MPS), gap / np.maximum(v_ego, HEADWAY_MIN_SPEED_MPS),
                       np.inf)
    return ttc, headway


def _cut_in_baselines(s, vehicle, dx, dy, ath, p_len, p_wid, p_v, p_ped, config):
    """Per agent mode (M,): its TTC, headway and RSS deficit now (state 0, the same for every
    candidate), its gap measured along the ego's heading alone (no corridor test: it is not in the
    ego's path yet); behind or beside the ego the gap is 0. Conventions as in collision_failures."""
    c0, s0 = math.cos(float(s[0, 0, THETA])), math.sin(float(s[0, 0, THETA]))
    lon0 = dx[0, 0].astype(float) * c0 + dy[0, 0].astype(float) * s0
    dth = ath[:, 0] - float(s[0, 0, THETA])
    cd, sd = np.cos(dth), np.abs(np.sin(dth))
    gap0 = np.maximum(lon0 - 0.5 * vehicle.length - (0.5 * p_len * np.abs(cd) + 0.5 * p_wid * sd), 0.0)
    v0, a0 = float(s[0, 0, V]), float(s[0, 0, A])
    v_lon = p_v[:, 0] * cd
    b_ttc, b_hw = _ttc_headway(gap0, np.full_like(gap0, v0), v_lon, (cd > FOLLOW_COS) & ~p_ped)
    same = (cd > SAME_DIRECTION_COS) & ~p_ped
    b_def = np.where(same, rss_safe_distance(v0, np.where(same, v_lon, 0.0), config.rss, accel_rear=a0) - gap0,
                     -np.inf)
    return b_ttc, b_hw, b_def


def _sideways(ex, ey, eth, ax, ay, ego_width, agent_width, ni, ti, mi) -> tuple[np.ndarray, np.ndarray]:
    """For triples (ni, ti, mi), in the frame of the ego now: whether the agent was in line with the ego
    now (laterally overlapping), and whether by state ti it had moved sideways towards the ego at
    least as far as the ego moved towards it (the agent made the approach, not the ego)."""
    ox, oy, c0, s0 = ex[0, 0], ey[0, 0], np.cos(eth[0, 0]), np.sin(eth[0, 0])

    def lateral(x, y):  # m, left of the ego's heading now, from its position now
        return -(x - ox) * s0 + (y - oy) * c0

    start, later = lateral(ax[mi, 0], ay[mi, 0]), lateral(ax[mi, ti], ay[mi, ti])
    side = np.where(start >= 0.0, 1.0, -1.0)
    in_line = np.abs(start) < 0.5 * (ego_width + agent_width[mi])
    return in_line, (start - later) * side >= lateral(ex[ni, ti], ey[ni, ti]) * side


def _cuts_in(ex, ey, eth, ax, ay, ego_width, agent_width, ni, ti, mi) -> np.ndarray:
    """For triples (ni, ti, mi) of an agent in the ego's corridor: True where the agent was not in line
    with the ego now and moved sideways into its path itself (``_sideways``): it cut in. Where the ego's
    own move brought it behind the agent (a lane change into a short gap), False: the ego made the
    relation, so it is judged from state 0 as before."""
    in_line, agent_moved = _sideways(ex, ey, eth, ax, ay, ego_width, agent_width, ni, ti, mi)
    return ~in_line & agent_moved


def _follower_closed_in(ex, ey, eth, ax, ay, ath, ego_width, agent_width, ni, ti, mi) -> np.ndarray:
    """For contacts (ni, ti, mi) with a same-direction agent behind the ego: True where the agent
    closed in, False where the ego's own sideways move did (s26). The agent was a follower already
    now (heading within 45 deg of the ego's, FOLLOW_COS: the close-call metric's following encounter;
    60 deg excused a red-light runner hitting the side of an ego turning 59.6 deg off its heading, s28),
    and in the frame of the ego now it was in line behind it (laterally overlapping) or moved towards
    it at least as far as the ego moved towards the agent. A lane change in front of a faster car in
    the next lane was excused as that car running into the ego's rear (ml+fallback, arterial, the
    held-out matrix's last collision), and so was a right turn in front of a red-light runner crossing
    from the left (s27, stress grid: the runner's eastward drive is a sideways move towards an ego
    heading north-east). Moving or at rest alike: a car that follows a turning ego on straight, 45-60
    deg off its heading now, is no longer excused either."""
    following = np.cos(ath[mi, 0] - eth[0, 0]) > FOLLOW_COS
    in_line, agent_moved = _sideways(ex, ey, eth, ax, ay, ego_width, agent_width, ni, ti, mi)
    return following & (in_line | agent_moved)


class LazyCollisionCheck:
    """The collision checks of one fixed candidate set (N, T, 7), run on demand: each candidate is
    checked at most once, the first time an index of it is passed to ``check``."""

    def __init__(self, states: np.ndarray, vehicle: VehicleParams, forecast: AgentForecast,
                 config: CollisionConfig, enabled: bool = True) -> None:
        """``enabled`` False (the collision family ablated): every candidate is collision-free."""
        self.states, self.vehicle, self.forecast, self.config = states, vehicle, forecast, config
        self.enabled = enabled
        count, steps = states.shape[:2]
        self.collides = np.zeros(count, bool)  # (N,) fails any collision-likelihood cause
        self.unsafe = np.zeros(count, bool)  # (N,) boxes overlap or the RSS distance is violated
        self.first_hit = np.full(count, steps)  # (N,) first colliding state index (T if none)
        self.checked = np.zeros(count, bool)

    def check(self, indices: np.ndarray) -> None:
        """Run the checks on the candidates ``indices`` (int array) not checked yet."""
        todo = indices[~self.checked[indices]]
        if not len(todo):
            return
        if not self.enabled:
            self.checked[todo] = True
            return
        masks, first_hit = collision_failures(self.states[todo], self.vehicle, self.forecast, self.config)
        collides = np.zeros(len(todo), bool)
        for mask in masks.values():
            collides |= mask
        self.collides[todo] = collides
        self.unsafe[todo] = masks["collision_agent"] | masks["collision_static"] | masks["unsafe_distance"]
        self.first_hit[todo] = first_hit
        self.checked[todo] = True
