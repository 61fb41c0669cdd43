"""Werling-style lane-aligned fallback candidates in the Frenet frame of the route centre line.

Longitudinal s(t) families (Werling et al. 2012, sample grids after his code, see
docs/fallback.md): speed keeping (quartic to a target speed), distance keeping behind the
leader (quintic to the constant-time-gap target), stopping at the stop line of the next link
that is not a priority link (quintic to rest), comfortable stops (jerk-limited to rest at a few
gentle decelerations, whatever lies ahead: what brakes early instead of late and hard) and an
emergency stop (maximum physical deceleration, jerk-limited; both closed form).
Speed keeping also aims at the *curve speed*: the fastest constant
speed at which following the reference line over the horizon stays within the comfort limits on
lateral acceleration, curvature rate and steering jerk (so a turn is driven through, and a car
stopped in a turn starts again, instead of only slowing to a stop). Lateral motion back to the lane
centre is a quintic d(s) in arc length (Werling's low-speed form, used at all speeds so a car at
rest does not move sideways); off the lane (|d| > OFF_LANE_M) a longer return, sized so the
quintic's curvature stays within the comfort bounds, is added.
Everything is vectorised: (N, T) arrays, converted to Trajectory rows with the reference line's
heading and curvature.

One family is not Werling's: ``proposal_path`` keeps the proposal's own path and re-times it
(comfortable stops, gentle speed reductions, the ego's and the proposal's final speed reached by a
smooth quartic; never past the proposal's last point).
A proposal that fails for its speed (a close call, RSS, its jerk) while its path is fine then has
a candidate a few centimetres from it, instead of only lane-centre ones: a turn already entered
on the planner's (rate-limited) path cannot be re-entered on the centre line at the same speed
without breaking the curvature-rate bound, which left only the physical tier's hard stops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits
from sncosim.geometry import polyline_arclength, project_to_polyline
from sncosim.types import AgentKind, Observation

# Werling's constant-time-gap following law: s_target = s_lead - (D0 + tau * v_lead).
FOLLOW_D0_M = 5.0
FOLLOW_TAU_S = 1.0
SPEED_KEEP_T_S = (2.0, 3.0, 4.0, 5.0)
SPEED_KEEP_DV = (0.0, -2.0, -4.0, -8.0)  # offsets from the speed limit (Werling: -8 ... +3)
FOLLOW_T_S = (2.0, 3.0, 4.0, 5.0)
FOLLOW_DS_M = (-3.0, 0.0, 3.0)  # Werling: ±3 m
STOP_T_S = (2.0, 3.0, 4.0, 5.0, 6.0, 8.0)  # Werling: 1 ... 8 s
STOP_DS_M = (-1.5, 0.0)  # only short of the line
STOP_LINE_GAP_M = 0.5  # m, front bumper short of the stop line when stopped
LATERAL_T_S = (2.5, 4.0)  # s at the current speed -> lateral return distance
LATERAL_MIN_M = (8.0, 16.0)  # m, minimum lateral return distances
CURVE_SPEED_FRACTIONS = (1.0, 0.7)  # speed-keeping targets as fractions of the curve speed
CURVE_LIMIT_MARGIN = 0.9  # of the comfort limits the curve speed uses (the Frenet -> Cartesian map adds a little)
CURVE_MIN_SPEED = 1.0  # m/s: below this the curve speed is not worth a candidate (a stop is one)
OFF_LANE_M = 1.0  # m from the route centre line: off the lane, a return sized to the comfort curvature is added
QUINTIC_CURVATURE_GAIN = 5.78  # max |d''| of a rest-to-rest quintic over L is 5.77 |h| / L² (10/sqrt(3))
QUINTIC_CURVATURE_RATE_GAIN = 60.0  # max |d'''| of a rest-to-rest quintic over L is 60 |h| / L³ (at its ends)
OFF_LANE_LONGER = 1.5  # a second, gentler off-lane return
OFF_LANE_MAX_M = 150.0  # m, longest off-lane return tried
PRIORITY_STATES = "GMO"
REF_DS_M = 0.5  # m, reference-line resampling
REF_SMOOTH_M = 4.0  # m, moving-average window on the reference heading (the shortest)
# s: at speed the window is this much travel (s20). A network's polyline kink of Δθ has, after both
# passes, |dκ/ds| <= Δθ / W²; at v that is a curvature rate v Δθ / W². With 4 m, a 15° kink of an
# OpenStreetMap street at 14 m/s needed 0.23 1/(m s) against the actuator's 0.153: every Werling
# candidate failed physical feasibility and only the corner-cutting proposal's own path was left (Monaco,
# idm+fallback: then the kerb). 0.5 s x v keeps kinks up to ~28° feasible at any speed; below 8 m/s the
# window stays 4 m (tight junction turns, where a longer one made the heading lag the path).
REF_SMOOTH_S = 0.5
# The curvature (dθ/ds of that heading) is averaged over the same window once more: a lane-join kink
# then has a triangle of curvature (continuous, |dκ/ds| <= Δθ / W²) instead of a box whose edges jump.
# With the box a 0.1 rad join inside a junction gave κ 0.024 1/m ending within 1 m, so every candidate
# at 10 m/s broke the curvature-rate bound (0.16 > 0.153 1/(m s)) and only the emergency stop was left
# (ml+fallback, s18). The heading itself is smoothed once: smoothing it twice made it lag the path in
# tight turns (footprints turned against the kerb).
# Jerk and deceleration are used this far below the physical limit: the Frenet -> Cartesian scaling
# adds a little. With the full 8 m/s² the emergency stop came out a hair beyond the limit wherever the
# route bends or the ego is off its centre line, failed physical feasibility, and so lost stage 6 to the
# comfortable stops even where every stop was hit while moving (s29, stress Monaco: a left-turner
# appearing 14 m ahead met at 3.6 m/s² instead of 8).
EMERGENCY_MARGIN = 0.95
EMERGENCY_STOP = "emergency_stop"  # the family name of the emergency stops
COMFORT_STOP = "comfort_stop"  # the family name of the comfortable stops
STOP_FAMILIES = (COMFORT_STOP, EMERGENCY_STOP)  # the stops stage 6 chooses from
# Comfortable stops (family 'comfort_stop'): jerk-limited to rest at these decelerations (m/s²; the
# last is 90 % of the nuPlan comfort bound 4.05), braking early and gently instead of late and hard.
COMFORT_STOP_DECELS = (1.5, 2.5, 3.6)
# m/s³: the tracker (sncosim.control) commands the plan's acceleration 0.3 s ahead through a 0.2 s
# actuator lag, so at a braking onset the executed jerk reaches about 1.5x the plan's; the paper's
# discomfort threshold 5 m/s³ / 1.5, with a 10 % margin
COMFORT_STOP_JERK = 3.0
PROPOSAL_PATH = "proposal_path"  # family of the re-timed candidates on the proposal's own path
PROPOSAL_SLOWDOWN_DV = (1.0, 2.0, 4.0)  # m/s below the ego's speed: proposal_path speed targets
PROPOSAL_SLOWDOWN_FRACTIONS = (0.5, 0.0)  # of the ego's speed: proposal_path speed targets
PROPOSAL_SLOWDOWN_T_S = (2.0, 3.0, 4.0)  # s to reach them
PROPOSAL_MIN_PATH_M = 0.5  # m: a proposal that moves less than this has no path to slow down on


@dataclass(frozen=True)
class ReferenceLine:
    """Resampled route centre line: s (K,), x, y, heading, curvature (1/m)."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray

    def at(self, s):
        return (np.interp(s, self.s, self.x), np.interp(s, self.s, self.y), np.interp(s, self.s, self.theta),
                np.interp(s, self.s, self.kappa))


def reference_smoothing_m(speed_mps: float) -> float:
    """m: the reference line's smoothing window at the ego's speed (REF_SMOOTH_M, REF_SMOOTH_S)."""
    return max(REF_SMOOTH_M, REF_SMOOTH_S * max(float(speed_mps), 0.0))


def reference_line(centerline: np.ndarray, arclength: np.ndarray, s_from: float, s_to: float,
                   smooth_m: float = REF_SMOOTH_M) -> ReferenceLine:
    """Centre line between arc lengths ``s_from`` and ``s_to`` (straight beyond its ends); heading and
    curvature each a moving average over ``smooth_m`` (m)."""
    s = np.arange(s_from, s_to + REF_DS_M, REF_DS_M)
    x = np.interp(s, arclength, centerline[:, 0])
    y = np.interp(s, arclength, centerline[:, 1])
    for end in (0, -1):  # straight extrapolation beyond the ends
        a, b = (centerline[0], centerline[1]) if end == 0 else (centerline[-2], centerline[-1])
        u = (b - a) / max(np.hypot(*(b - a)), 1e-9)
        beyond = (s < arclength[0]) if end == 0 else (s > arclength[-1])
        if beyond.any():
            base = centerline[0] if end == 0 else centerline[-1]
            ds = s[beyond] - (arclength[0] if end == 0 else arclength[-1])
            x[beyond] = base[0] + u[0] * ds
            y[beyond] = base[1] + u[1] * ds
    th = np.unwrap(np.arctan2(_gradient(y), _gradient(x)))
    w = max(int(round(smooth_m / REF_DS_M)), 1)
    if len(th) > w:
        th = _moving_average(th, w)
    kappa = _gradient(th, REF_DS_M)
    if len(kappa) > w:
        kappa = _moving_average(kappa, w)
    return ReferenceLine(s=s, x=x, y=y, theta=th, kappa=kappa)


def _grid(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of ``a`` (K,) and ``b`` (M,): np.meshgrid(a, b, indexing="ij") raveled, (K M,) each."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.repeat(a, len(b)), np.concatenate([b] * len(a))


def _gradient(f: np.ndarray, dx: float = 1.0) -> np.ndarray:
    """np.gradient(f, dx) of a 1-D array (the same floats: central differences, one-sided at the ends),
    without its generic-axis bookkeeping."""
    out = np.empty_like(f)
    out[1:-1] = (f[2:] - f[:-2]) / (2.0 * dx)
    out[0] = (f[1] - f[0]) / dx
    out[-1] = (f[-1] - f[-2]) / dx
    return out


def _moving_average(values: np.ndarray, w: int) -> np.ndarray:
    """Centred moving average over ``w`` samples, the ends held."""
    pad = np.concatenate([np.full(w // 2, values[0]), values, np.full(w - 1 - w // 2, values[-1])])
    return np.convolve(pad, np.ones(w) / w, mode="valid")


def quartic_speed(s0, v0, a0, v1, T, t):
    """Quartic s(t) with s(0)=s0, ṡ(0)=v0, s̈(0)=a0, ṡ(T)=v1, s̈(T)=0; constant speed after T.

    Inputs broadcast to (N, 1) against t (T,); returns s, ṡ, s̈, s⃛ (N, T)."""
    return _poly_then_hold(s0, v0, a0, *quartic_coefficients(v0, a0, v1, T), T, t)


def quartic_coefficients(v0, a0, v1, T):
    """(c3, c4, c5 = 0) of quartic_speed's polynomial."""
    A_ = v1 - v0 - a0 * T
    B_ = -a0
    c3 = (3 * A_ - B_ * T) / (3 * T**2)
    c4 = (B_ * T - 2 * A_) / (4 * T**3)
    return c3, c4, 0.0


def quintic(s0, v0, a0, s1, v1, a1, T, t):
    """Quintic with both end states fixed (s, ṡ, s̈ at 0 and T); constant speed v1 after T."""
    return _poly_then_hold(s0, v0, a0, *quintic_coefficients(s0, v0, a0, s1, v1, a1, T), T, t)


def quintic_coefficients(s0, v0, a0, s1, v1, a1, T):
    """(c3, c4, c5) of quintic's polynomial."""
    h = s1 - s0 - v0 * T - 0.5 * a0 * T**2
    dv = v1 - v0 - a0 * T
    da = a1 - a0
    c3 = (10 * h - 4 * dv * T + 0.5 * da * T**2) / T**3
    c4 = (-15 * h + 7 * dv * T - da * T**2) / T**4
    c5 = (6 * h - 3 * dv * T + 0.5 * da * T**2) / T**5
    return c3, c4, c5


def _poly_then_hold(s0, v0, a0, c3, c4, c5, T, t):
    # array inputs as (N, 1) columns, scalars as they are (the same floats, without broadcast copies)
    s0, v0, a0, c3, c4, c5, T = (np.asarray(v, float).reshape(-1, 1) if np.ndim(v) else v
                                 for v in (s0, v0, a0, c3, c4, c5, T))
    tc = np.minimum(t[None], T)
    tc2, tc3, tc4 = tc**2, tc**3, tc**4
    p = s0 + v0 * tc + 0.5 * a0 * tc2 + c3 * tc3 + c4 * tc4 + c5 * tc**5
    dp = v0 + a0 * tc + 3 * c3 * tc2 + 4 * c4 * tc3 + 5 * c5 * tc4
    ddp = a0 + 6 * c3 * tc + 12 * c4 * tc2 + 20 * c5 * tc3
    dddp = 6 * c3 + 24 * c4 * tc + 60 * c5 * tc2
    after = t[None] > T
    s = np.where(after, p + dp * (t[None] - T), p)
    return s, dp, np.where(after, 0.0, ddp), np.where(after, 0.0, dddp)


def emergency_profile(s0, v0, a0, t, limits: FeasibilityLimits = PHYSICAL):
    """Brake at the physical maximum (less EMERGENCY_MARGIN), jerk-limited on the way in and out, to rest;
    (1, T) arrays."""
    return smooth_stops(s0, v0, min(a0, limits.max_accel), t, EMERGENCY_MARGIN * limits.max_lon_jerk,
                        [EMERGENCY_MARGIN * limits.max_decel])


def smooth_stops(s0: float, v0: float, a0, t: np.ndarray, jerk, decels) -> tuple[np.ndarray, ...]:
    """Closed-form jerk-limited stops to rest, one per deceleration in ``decels`` (m/s², > 0): the
    acceleration goes from ``a0`` to -b at ``jerk`` (m/s³), holds, and is released at ``jerk`` so it
    reaches 0 as the speed does (a² = 2 jerk v); an ego already braking harder than b keeps its
    deceleration. ``a0`` and ``jerk`` are scalars or one per deceleration (each row is the stop it
    would be alone). Returns s, v, a, jerk (K, T) at times ``t`` (s)."""
    if np.ndim(a0):
        a0 = np.asarray(a0, float)[:, None]
    b = np.maximum(np.asarray(decels, float)[:, None], -a0)  # (K, 1)
    j = np.asarray(jerk, float)[:, None] if np.ndim(jerk) else float(jerk)
    tt = t[None, :]
    if v0 <= 1e-6:
        z = np.zeros((len(b), len(t)))
        return z + s0, z, z, z
    t1 = (a0 + b) / j  # ramp from a0 down to -b
    # release already in the ramp: v0 + a0 τ - j τ²/2 = (a0 - j τ)² / (2 j)
    t_curve = (a0 + np.sqrt(0.5 * a0 * a0 + j * v0)) / j
    inside = (a0 < 0) & (v0 <= a0 * a0 / (2 * j))  # already past the release curve: release now
    ramp_release = (t_curve < t1) | inside
    t_r = np.where(inside, 0.0, np.where(ramp_release, np.minimum(t_curve, t1), 0.0))
    # ramp-released: state at t_r from the ramp; else ramp, then hold -b until v = b² / (2 j)
    v1 = v0 + a0 * t1 - 0.5 * j * t1 * t1
    s1 = a0 * t1 * t1 / 2 + v0 * t1 - j * t1**3 / 6
    t2 = np.maximum(v1 - b * b / (2 * j), 0.0) / b
    t_r = np.where(ramp_release, t_r, t1 + t2)
    a_r = np.where(ramp_release, a0 - j * t_r, -b)
    v_r = np.where(ramp_release, v0 + a0 * t_r - 0.5 * j * t_r**2, v1 - b * t2)
    s_r = np.where(ramp_release, v0 * t_r + 0.5 * a0 * t_r**2 - j * t_r**3 / 6, s1 + v1 * t2 - 0.5 * b * t2 * t2)
    v_r = np.maximum(v_r, 1e-9)
    j_r = np.where(a_r < 0, a_r * a_r / (2 * v_r), j)  # = jerk on the release curve
    t_e = t_r - np.minimum(a_r, 0.0) / j_r  # at rest
    s_e = s_r + v_r * (t_e - t_r) + 0.5 * a_r * (t_e - t_r) ** 2 + j_r * (t_e - t_r) ** 3 / 6
    # evaluate per phase
    in_ramp = tt < np.where(ramp_release, t_r, t1)
    in_hold = ~in_ramp & (tt < t_r)
    in_rel = (tt >= t_r) & (tt < t_e)
    u = tt - t1
    w = tt - t_r
    s = np.where(in_ramp, v0 * tt + 0.5 * a0 * tt**2 - j * tt**3 / 6,
        np.where(in_hold, s1 + v1 * u - 0.5 * b * u * u,
        np.where(in_rel, s_r + v_r * w + 0.5 * a_r * w * w + j_r * w**3 / 6, s_e)))
    v = np.where(in_ramp, v0 + a0 * tt - 0.5 * j * tt**2, np.where(in_hold, v1 - b * u,
        np.where(in_rel, v_r + a_r * w + 0.5 * j_r * w * w, 0.0)))
    a = np.where(in_ramp, a0 - j * tt, np.where(in_hold, -b, np.where(in_rel, a_r + j_r * w, 0.0)))
    jk = np.where(in_ramp, -j, np.where(in_hold, 0.0, np.where(in_rel, j_r, 0.0)))
    return s0 + s, np.maximum(v, 0.0), a, jk


def comfortable_stop_distance(v0: float, a0: float) -> float:
    """m the ego travels to rest in the firmest comfortable stop (family ``comfort_stop``: COMFORT_STOP_JERK
    to the last of COMFORT_STOP_DECELS, released as the speed reaches 0) from speed ``v0`` (m/s) and
    acceleration ``a0`` (m/s²); the shortest stop the layer has without braking in harshly."""
    s, _, _, _ = smooth_stops(0.0, max(float(v0), 0.0), float(a0), np.array([0.0, 1e4]), COMFORT_STOP_JERK,
                              [COMFORT_STOP_DECELS[-1]])
    return float(s[0, -1])


@dataclass(frozen=True)
class Candidates:
    """N candidate trajectories (N, T, 7) with their family names (N,)."""

    states: np.ndarray
    family: np.ndarray  # (N,) str
    s_end: np.ndarray  # (N,) arc length of the last state along the reference line
    s0: float  # arc length of the ego now
    lateral_length: np.ndarray  # (N,) m of arc length over which d returns to the centre
    arc: np.ndarray | None = None  # (N, T) arc length s of every state along ``ref``
    ref: ReferenceLine | None = None
    lateral_start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the ego's (d, d', d'') now

    def path_states(self, length: float, s: np.ndarray) -> np.ndarray:
        """States (K, 7) of the lateral profile of return length ``length`` (m) at arc lengths ``s``
        (K,): x, y and heading as every candidate with that profile has them there (v, a, j zero).
        A candidate's footprint is a function of its arc length alone."""
        d, dp, dpp = _lateral(*self.lateral_start, np.full((1, 1), length), np.clip(s - self.s0, 0.0, None)[None])
        z = np.zeros_like(d)
        return frenet_to_states(self.ref, s[None], z, z, z, d, dp, dpp)[0]


def leader_on_route(obs: Observation, ref: ReferenceLine, s_ego: float):
    """(s_rear_of_leader, speed along route) of the nearest vehicle ahead in the ego's lane, or None."""
    e = obs.ego
    reach = ref.s[-1] - s_ego
    c, sn, reach2 = np.cos(e.theta), np.sin(e.theta), reach * reach
    veh = [a for a in obs.agents if a.kind != AgentKind.PEDESTRIAN
           and (a.x - e.x) * c + (a.y - e.y) * sn > -5.0
           and (a.x - e.x) ** 2 + (a.y - e.y) ** 2 < reach2]
    if not veh:
        return None
    pts = np.array([[a.x, a.y] for a in veh])
    s, d, _ = project_to_polyline(pts, obs.route.centerline, obs.route.arclength)
    w = np.array([a.width for a in veh])
    ln = np.array([a.length for a in veh])
    ahead = (s > s_ego) & (np.abs(d) < 0.5 * (obs.vehicle.width + w) + 0.3) & (s < ref.s[-1] - 1.0)
    if not ahead.any():
        return None
    i = np.flatnonzero(ahead)[np.argmin(s[ahead])]
    th_r = np.interp(s[i], ref.s, ref.theta)
    v = max(veh[i].v, 0.0) * np.cos(veh[i].theta - th_r)
    if veh[i].stopped_for_s >= 2.0:
        v = 0.0
    return s[i] - 0.5 * ln[i], max(v, 0.0)


def curve_speed(ref: ReferenceLine, s0: float, horizon: float, v_max: float,
                limits: FeasibilityLimits = COMFORT) -> float:
    """The fastest constant speed (m/s, <= ``v_max``) at which the ego can follow ``ref`` from arc length
    ``s0`` for ``horizon`` s within CURVE_LIMIT_MARGIN of ``limits``' lateral acceleration (v² κ),
    curvature rate (v dκ/ds) and steering jerk (v² dκ/ds); 0 when it is below CURVE_MIN_SPEED."""
    dk = np.abs(_gradient(ref.kappa, REF_DS_M))
    k = np.abs(ref.kappa)
    m = CURVE_LIMIT_MARGIN
    with np.errstate(divide="ignore"):
        v_point = np.minimum.reduce([
            np.sqrt(m * limits.max_lat_accel / k),
            m * limits.max_curvature_rate / dk,
            np.sqrt(m * limits.max_steering_jerk / dk),
            np.full(k.shape, v_max),
        ])
    v_point = np.where(k > m * limits.max_curvature, 0.0, v_point)
    ahead = ref.s >= s0 - 1.0
    if not ahead.any():
        return float(v_max)
    s_ahead, v_min_ahead = ref.s[ahead], np.minimum.accumulate(v_point[ahead])  # slowest bound up to s
    speeds = np.linspace(v_max, CURVE_MIN_SPEED, 25)
    ok = speeds <= np.interp(s0 + speeds * horizon + 2.0, s_ahead, v_min_ahead)
    return float(speeds[np.argmax(ok)]) if ok.any() else 0.0


def off_lane_return_length(d0: float, dp0: float, v: float, shortest: float,
                           limits: FeasibilityLimits = COMFORT) -> float:
    """Shortest return length L (m, >= ``shortest``) from lateral offset ``d0`` (m) and slope ``dp0`` whose
    quintic d(s) keeps curvature (5.78 h / L²), curvature rate (60 h v / L³) and steering jerk (60 h v² / L³)
    within CURVE_LIMIT_MARGIN of ``limits`` at speed ``v`` (h = |d0 + dp0 L|, the offset to undo)."""
    m, v = CURVE_LIMIT_MARGIN, max(v, 1.0)
    k_ok = m * min(limits.max_curvature, limits.max_lat_accel / v**2)
    dk_ok = m * min(limits.max_curvature_rate / v, limits.max_steering_jerk / v**2)
    for length in np.geomspace(max(shortest, 1.0), OFF_LANE_MAX_M, 24):
        h = abs(d0 + dp0 * length)
        if QUINTIC_CURVATURE_GAIN * h / length**2 <= k_ok and QUINTIC_CURVATURE_RATE_GAIN * h / length**3 <= dk_ok:
            return float(length)
    return OFF_LANE_MAX_M


def generate_candidates(obs: Observation, steps: int, dt: float,
                        off: frozenset[str] = frozenset()) -> tuple[Candidates, ReferenceLine]:
    """Candidates of ``steps`` + 1 states at ``dt`` from the ego's current state; ``off``: candidate
    families not to generate (config.CANDIDATE_FAMILIES; the emergency stop is always there)."""
    ego, veh, route = obs.ego, obs.vehicle, obs.route
    t = dt * np.arange(steps + 1)
    v_lim = max(min(obs.speed_limit, veh.max_speed), 0.0)
    reach = max(ego.v, v_lim) * t[-1] + 0.5 * veh.max_accel * t[-1] ** 2 + 40.0
    s_guess = float(obs.route_progress)
    ref = reference_line(route.centerline, route.arclength, s_guess - 10.0, s_guess + reach,
                         reference_smoothing_m(ego.v))
    s0, d0, _ = project_to_polyline(np.array([[ego.x, ego.y]]), route.centerline, route.arclength)
    s0, d0 = float(s0[0]), float(d0[0])
    th_r, k_r = float(np.interp(s0, ref.s, ref.theta)), float(np.interp(s0, ref.s, ref.kappa))
    one = 1.0 - k_r * d0
    dth = float(np.arctan2(np.sin(ego.theta - th_r), np.cos(ego.theta - th_r)))
    cos_d = max(np.cos(dth), 0.1)
    sd0 = ego.v * cos_d / one
    sdd0 = ego.a * cos_d / one
    dp0 = one * np.tan(dth)
    dpp0 = one / cos_d**2 * (ego.kappa * one / cos_d - k_r) - k_r * dp0 * np.tan(dth)

    lon: list[tuple] = []  # (family, s, sd, sdd, sddd) each (n, T)
    poly: list[tuple] = []  # (family, c3, c4, c5, T) of the polynomial families, evaluated together below
    targets = []
    if "speed_keeping" not in off:
        targets += [*(v_lim + np.array(SPEED_KEEP_DV)), ego.v, 0.5 * ego.v, 0.0]
    if "curve_speed" not in off:
        targets += list(curve_speed(ref, s0, t[-1], v_lim) * np.array(CURVE_SPEED_FRACTIONS))
    if targets:
        v1 = np.unique(np.clip(targets, 0, v_lim))
        V1, TT = _grid(v1, SPEED_KEEP_T_S)
        poly.append(("speed_keeping", *quartic_coefficients(sd0, sdd0, V1, TT), TT))
    lead = leader_on_route(obs, ref, s0) if "distance_keeping" not in off else None
    if lead is not None:
        s_lead, v_lead = lead
        TT, DS = _grid(FOLLOW_T_S, FOLLOW_DS_M)
        target = s_lead + v_lead * TT - (FOLLOW_D0_M + FOLLOW_TAU_S * v_lead) - veh.front_from_rear_axle + DS
        poly.append(("distance_keeping", *quintic_coefficients(s0, sd0, sdd0, target, v_lead, 0.0, TT), TT))
    stop = next((lk for lk in obs.links_ahead if lk.state not in PRIORITY_STATES and lk.distance > 0), None)
    if stop is not None and "stopping" not in off:
        TT, DS = _grid(STOP_T_S, STOP_DS_M)
        target = s0 + stop.distance - STOP_LINE_GAP_M + DS
        poly.append(("stopping", *quintic_coefficients(s0, sd0, sdd0, target, 0.0, 0.0, TT), TT))
    if poly:  # one evaluation for all rows: each row's floats are those of its own quartic_speed / quintic
        n_rows = [len(x[4]) for x in poly]
        cols = [np.concatenate([np.broadcast_to(x[k], n) for x, n in zip(poly, n_rows)]) for k in (1, 2, 3, 4)]
        profile = _poly_then_hold(s0, sd0, sdd0, *cols, t)
        ends = np.cumsum([0, *n_rows])
        lon += [(x[0], *(p[a:b] for p in profile)) for x, a, b in zip(poly, ends[:-1], ends[1:])]
    # the comfortable stops and the emergency stop (emergency_profile's) in one evaluation
    n_comfort = len(COMFORT_STOP_DECELS) if COMFORT_STOP not in off else 0
    stops = smooth_stops(s0, sd0, [sdd0] * n_comfort + [min(sdd0, PHYSICAL.max_accel)], t,
                         [COMFORT_STOP_JERK] * n_comfort + [EMERGENCY_MARGIN * PHYSICAL.max_lon_jerk],
                         [*COMFORT_STOP_DECELS[:n_comfort], EMERGENCY_MARGIN * PHYSICAL.max_decel])
    if n_comfort:
        lon.append((COMFORT_STOP, *(x[:n_comfort] for x in stops)))
    lon.append((EMERGENCY_STOP, *(x[n_comfort:] for x in stops)))

    fam = np.concatenate([np.full(len(x[1]), x[0], dtype=object) for x in lon])
    S = np.concatenate([x[1] for x in lon])
    SD = np.concatenate([x[2] for x in lon])
    SDD = np.concatenate([x[3] for x in lon])
    SDDD = np.concatenate([x[4] for x in lon])
    n_lon = len(S)
    on_ref = ref.at(S)  # the reference line under each longitudinal profile, shared by its lateral profiles
    on_ref = (*on_ref, np.sin(on_ref[2]), np.cos(on_ref[2]))
    lat_len = [max(m, ego.v * T) for T, m in zip(LATERAL_T_S, LATERAL_MIN_M)]
    # off the lane: returns whose curvature and its rate stay comfortable
    if abs(d0) > OFF_LANE_M and "off_lane_return" not in off:
        off_len = off_lane_return_length(d0, dp0, ego.v, max(lat_len))
        lat_len += [off_len, OFF_LANE_LONGER * off_len]
    lat_len = np.array(lat_len)
    L = np.repeat(lat_len, n_lon)[:, None]
    S, SD, SDD, SDDD = (np.concatenate([x] * len(lat_len)) for x in (S, SD, SDD, SDDD))  # rows repeated per profile
    fam = np.concatenate([fam] * len(lat_len))
    sig = np.clip(S - s0, 0.0, None)
    d, dp, dpp = _lateral(d0, dp0, dpp0, L, sig)
    states = frenet_to_states(ref, S, SD, SDD, SDDD, d, dp, dpp,
                              at=tuple(np.concatenate([x] * len(lat_len)) for x in on_ref))
    return Candidates(states=states, family=fam, s_end=S[:, -1], s0=s0, lateral_length=L[:, 0], arc=S, ref=ref,
                      lateral_start=(d0, float(dp0), float(dpp0))), ref


def proposal_path_candidates(proposal: np.ndarray, obs: Observation, dt: float) -> Candidates | None:
    """Family PROPOSAL_PATH: the proposal's path (T, 7) re-timed from the ego's speed and
    acceleration: comfortable stops (COMFORT_STOP_DECELS at COMFORT_STOP_JERK) and quartics to the
    ego's speed, the proposal's final speed and the reductions PROPOSAL_SLOWDOWN_* (a proposal that
    fails only for a jerk spike gets its smooth twin); a profile that would run past the proposal's last point is
    dropped (the path is not extrapolated). x, y, heading and curvature are the proposal's at the
    same arc length; None when the proposal is not finite or moves less than PROPOSAL_MIN_PATH_M."""
    states = np.asarray(proposal, dtype=float)
    if not np.isfinite(states[:, :6]).all():
        return None
    seg = np.hypot(np.diff(states[:, 0]), np.diff(states[:, 1]))
    path_s = np.concatenate([[0.0], np.cumsum(seg)])
    if path_s[-1] < PROPOSAL_MIN_PATH_M:
        return None
    ego = obs.ego
    t = dt * np.arange(len(states))
    v0, a0 = max(float(ego.v), 0.0), float(ego.a)
    profiles = [smooth_stops(0.0, v0, a0, t, COMFORT_STOP_JERK, COMFORT_STOP_DECELS)]
    v_end = float(states[-1, 3])
    v1 = np.unique(np.clip([v0, v_end, *(v0 - np.array(PROPOSAL_SLOWDOWN_DV)),
                            *(v0 * np.array(PROPOSAL_SLOWDOWN_FRACTIONS))], 0.0, None))
    profiles.append(quartic_speed(0.0, v0, a0, *_grid(v1, PROPOSAL_SLOWDOWN_T_S), t))
    S, SD, SDD, SDDD = (np.concatenate(x) for x in zip(*profiles))
    keep = (S[:, -1] <= path_s[-1] + 1e-6) & (SD >= -1e-9).all(axis=1)
    if not keep.any():
        return None
    S, SD, SDD, SDDD = S[keep], SD[keep], SDD[keep], SDDD[keep]
    theta = np.unwrap(states[:, 2])
    # where the proposal stands still (zero-length segments) np.interp takes the first of equal arc lengths
    out = np.stack([np.interp(S, path_s, states[:, 0]), np.interp(S, path_s, states[:, 1]),
                    np.interp(S, path_s, theta), SD, SDD, np.interp(S, path_s, states[:, 5]), SDDD], axis=-1)
    n = len(out)
    return Candidates(states=out, family=np.full(n, PROPOSAL_PATH, dtype=object), s_end=S[:, -1], s0=0.0,
                      lateral_length=np.full(n, np.nan), arc=None, ref=None)


def with_proposal_path(werling: Candidates, extra: Candidates | None) -> Candidates:
    """``werling`` followed by the proposal_path candidates ``extra`` (if any). Rows of ``extra`` carry
    NaN in ``arc`` and ``lateral_length``: their footprint is not a function of the reference line."""
    if extra is None:
        return werling
    arc = None if werling.arc is None else np.concatenate([werling.arc, np.full(extra.states.shape[:2], np.nan)])
    return Candidates(states=np.concatenate([werling.states, extra.states]),
                      family=np.concatenate([werling.family, extra.family]),
                      s_end=np.concatenate([werling.s_end, np.full(len(extra.states), np.nan)]), s0=werling.s0,
                      lateral_length=np.concatenate([werling.lateral_length, extra.lateral_length]),
                      arc=arc, ref=werling.ref, lateral_start=werling.lateral_start)


def _lateral(d0, dp0, dpp0, L, sig):
    """Quintic d(σ) from (d0, d0', d0'') to (0, 0, 0) over σ in [0, L]; zero beyond. (N, T) each."""
    h = -d0 - dp0 * L - 0.5 * dpp0 * L**2
    dv = -dp0 - dpp0 * L
    da = -dpp0
    c3 = (10 * h - 4 * dv * L + 0.5 * da * L**2) / L**3
    c4 = (-15 * h + 7 * dv * L - da * L**2) / L**4
    c5 = (6 * h - 3 * dv * L + 0.5 * da * L**2) / L**5
    x = np.minimum(sig, L)
    x2, x3, x4 = x**2, x**3, x**4
    d = d0 + dp0 * x + 0.5 * dpp0 * x2 + c3 * x3 + c4 * x4 + c5 * x**5
    dp = dp0 + dpp0 * x + 3 * c3 * x2 + 4 * c4 * x3 + 5 * c5 * x4
    dpp = dpp0 + 6 * c3 * x + 12 * c4 * x2 + 20 * c5 * x3
    beyond = sig >= L
    return np.where(beyond, 0.0, d), np.where(beyond, 0.0, dp), np.where(beyond, 0.0, dpp)


def frenet_to_states(ref: ReferenceLine, s, sd, sdd, sddd, d, dp, dpp, at=None) -> np.ndarray:
    """Frenet (s(t) and d(s) with derivatives) -> trajectory rows (N, T, 7) x, y, θ, v, a, κ, j.

    Standard conversion with the reference curvature's derivative neglected; v, a, j are the
    arc-length rates scaled by (1 − κ_r d)/cos Δθ. ``at``: ``ref.at(s)`` when the caller has it,
    optionally followed by the sine and cosine of its heading.
    """
    xr, yr, thr, kr, *trig = ref.at(s) if at is None else at
    sin_r, cos_r = trig if trig else (np.sin(thr), np.cos(thr))
    one = 1.0 - kr * d
    dth = np.arctan2(dp, one)
    c = np.cos(dth)
    g = one / c
    x = xr - sin_r * d
    y = yr + cos_r * d
    kappa = ((dpp + kr * dp * np.tan(dth)) * c * c / one + kr) * c / one
    return np.stack([x, y, thr + dth, sd * g, sdd * g, kappa, sddd * g], axis=-1)


__all__ = ["Candidates", "ReferenceLine", "comfortable_stop_distance", "generate_candidates",
           "proposal_path_candidates", "with_proposal_path", "reference_line", "quintic", "quartic_speed",
           "emergency_profile", "frenet_to_states", "polyline_arclength"]
