"""Ego motion between plans: a trajectory tracker and a kinematic bicycle with actuator lags.

The planner's trajectory is a wish; the executed motion comes from this vehicle model, so it is
physically plausible (no teleport to the planned pose). Reference point: the rear axle.
- Longitudinal: the wanted acceleration at the end of the control step is the plan's
  acceleration one step ahead plus speed-error feedback; the command is that wish passed through
  the inverse of the discrete actuator lag (nuPlan: 0.2 s, integrated in SUBSTEPS sub-steps), so
  the executed acceleration meets the plan's at every step and the executed jerk is the plan's,
  not 1.2-1.5x it (commanding the plan's acceleration a lag ahead overshot at every replan). The
  actuator follows within the accel/decel limits and
  the physical jerk bound ``VehicleParams.max_jerk`` (every integration sub-step changes the
  executed acceleration by at most max_jerk * h). Braking towards rest is released so that the
  deceleration reaches 0 as the speed does, within the same jerk bound (no stopping jolt).
- Lateral: the plan's own curvature as feedforward (read half a step plus the steering lag
  ahead) with rear-wheel feedback on the lateral and heading errors to the planned path
  (Samson's path-following law for a rear-axle reference); steering angle =
  atan(kappa * wheelbase), with a first-order lag (nuPlan: 0.05 s) and the steering limit. Pure
  pursuit, used before, aims at a point 4-9 m ahead and so cuts every corner: in SUMO's tight
  right turns the executed path left the plan by 0.3 m within 1 s and the ego's inner side hit
  the kerb corner whatever the planner planned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sncosim.geometry import wrap_angle
from sncosim.types import EgoState, Trajectory, VehicleParams

SPEED_GAIN = 1.0  # 1/s: acceleration per m/s of speed error
# Lateral feedback: the path errors obey e'' + 2 zeta w e' + w^2 e = 0 in arc length, w (1/m) the
# smaller of LATERAL_WN_M and LATERAL_WN_S / v (a time-domain bound keeps it calm at speed).
LATERAL_WN_M = 0.5  # 1/m
LATERAL_WN_S = 2.0  # rad/s
LATERAL_ZETA = 1.0  # critically damped
SUBSTEPS = 4  # integration sub-steps per control step
PROJECTION_WINDOW = 10  # plan segments searched for the vehicle's position


@dataclass(frozen=True)
class VehicleState:
    """Full state of the vehicle model: rear-axle pose, speed, actual acceleration and steering."""

    time: float  # s
    x: float  # m
    y: float  # m
    theta: float  # rad
    v: float  # m/s
    a: float  # m/s^2 (actual, after the actuator lag)
    steer: float  # rad (road-wheel angle)
    # m/s^3: mean jerk of the executed acceleration over the last step, (a - a_prev) / dt, i.e.
    # exactly the finite difference of consecutive ``a``; |jerk| <= VehicleParams.max_jerk
    # because every sub-step is jerk-limited (0 for a state not produced by step_vehicle).
    jerk: float = 0.0

    def ego_state(self, vehicle: VehicleParams) -> EgoState:
        kappa = math.tan(self.steer) / vehicle.wheelbase
        return EgoState(self.time, self.x, self.y, self.theta, self.v, self.a, kappa, self.jerk)


@dataclass(frozen=True)
class Command:
    """What the tracker asks of the actuators."""

    accel: float  # m/s^2
    steer: float  # rad


def lag_response(dt: float, lag: float) -> float:
    """Fraction of a step change in command (0-1] that the first-order actuator of time constant
    ``lag`` (s) has executed after one control step of ``dt`` s, integrated as step_vehicle does
    (SUBSTEPS explicit sub-steps): a_end = a + lag_response * (a_cmd - a). 0.414 at dt 0.1, lag 0.2."""
    if lag <= 0.0:
        return 1.0
    return 1.0 - (1.0 - min(dt / SUBSTEPS / lag, 1.0)) ** SUBSTEPS


def track(state: VehicleState, plan: Trajectory, vehicle: VehicleParams, dt: float | None = None) -> Command:
    """Acceleration and steering commands that follow ``plan`` from ``state`` over the next
    control step of ``dt`` s (default: the plan's step) (pure)."""
    dt = plan.dt if dt is None else dt
    s = plan.states
    pts = s[:, :2].tolist()  # plain floats: this runs every step, numpy overhead dominates
    n = len(pts)
    # 1. where on the plan are we (nearest segment among the first few: plans start at the ego)
    best, seg, frac = float("inf"), 0, 0.0
    for i in range(min(n - 1, PROJECTION_WINDOW)):
        (x0, y0), (x1, y1) = pts[i], pts[i + 1]
        dx, dy = x1 - x0, y1 - y0
        l2 = dx * dx + dy * dy
        u = 0.0 if l2 < 1e-12 else min(max(((state.x - x0) * dx + (state.y - y0) * dy) / l2, 0.0), 1.0)
        fx, fy = x0 + u * dx - state.x, y0 + u * dy - state.y
        d2 = fx * fx + fy * fy
        if d2 < best:
            best, seg, frac = d2, i, u
    # 2. longitudinal: wanted acceleration at the end of the step = the plan's there + feedback on
    #    the speed error here; the command inverts the actuator lag so the executed one meets it
    t_here = seg + frac  # plan index of the projection (fractional)
    v_plan = _interp(s, 3, t_here, n)
    a_want = _interp(s, 4, t_here + dt / max(plan.dt, 1e-6), n) + SPEED_GAIN * (v_plan - state.v)
    accel = state.a + (a_want - state.a) / lag_response(dt, vehicle.accel_lag)
    # 3. lateral: the plan's curvature ahead (mid-step + steering lag) as feedforward, rear-wheel
    #    feedback on the signed lateral error e (m, left +) and heading error to the planned path
    if all(abs(x - pts[0][0]) + abs(y - pts[0][1]) < 1e-9 for x, y in pts):
        kappa = 0.0  # standing plan: hold the wheel straight
    else:
        (x0, y0), (x1, y1) = pts[seg], pts[seg + 1]
        dx, dy = x1 - x0, y1 - y0
        norm = math.hypot(dx, dy)
        e = 0.0 if norm < 1e-9 else (dx * (state.y - y0) - dy * (state.x - x0)) / norm
        theta_path = float(s[seg, 2]) + frac * _wrap(float(s[seg + 1, 2]) - float(s[seg, 2]))
        e_theta = _wrap(state.theta - theta_path)
        lead = (0.5 * dt + vehicle.steer_lag) / max(plan.dt, 1e-6)
        kappa_ff = _interp(s, 5, t_here + lead, n)
        wn = min(LATERAL_WN_M, LATERAL_WN_S / max(state.v, 0.5))
        k_theta, k_e = 2.0 * LATERAL_ZETA * wn, wn * wn
        sinc = 1.0 if abs(e_theta) < 1e-6 else math.sin(e_theta) / e_theta
        denom = max(1.0 - kappa_ff * e, 0.2)  # the path's centre of curvature is far from the ego
        kappa = kappa_ff * math.cos(e_theta) / denom - k_theta * e_theta - k_e * e * sinc
    steer = math.atan(kappa * vehicle.wheelbase)
    return Command(accel=float(accel), steer=float(steer))


def _wrap(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi); a float, without geometry.wrap_angle's numpy overhead
    (the tracker runs every step)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _interp(s, column: int, index: float, n: int) -> float:
    """Plan column ``column`` at fractional row ``index``, linear, held at the ends."""
    if index <= 0.0:
        return float(s[0, column])
    if index >= n - 1:
        return float(s[n - 1, column])
    i = int(index)
    u = index - i
    return float(s[i, column]) * (1.0 - u) + float(s[i + 1, column]) * u


def release_decel(v: float, max_jerk: float, h: float) -> float:
    """Largest deceleration (m/s^2, >= 0) at speed ``v`` (m/s) from which the brakes can still be
    released to 0 exactly at rest, changing the acceleration by at most ``max_jerk`` (m/s^3) in
    each explicit-Euler sub-step of ``h`` s.

    Discrete form of |a| <= sqrt(2 j v): releasing from m * j * h takes m sub-steps and loses
    j * h^2 * m (m + 1) / 2 of speed, so m = (sqrt(1 + 8 v / (j h^2)) - 1) / 2.
    """
    if max_jerk <= 0.0 or h <= 0.0:
        return math.inf
    m = (math.sqrt(1.0 + 8.0 * max(v, 0.0) / (max_jerk * h * h)) - 1.0) / 2.0
    return m * max_jerk * h


def step_vehicle(state: VehicleState, cmd: Command, dt: float, vehicle: VehicleParams) -> VehicleState:
    """Advance the kinematic bicycle (rear axle) by ``dt`` seconds under ``cmd`` (pure).

    The executed acceleration follows the command through the actuator lag, within
    [-max_decel, max_accel], changes by at most max_jerk per second, and its deceleration never
    exceeds what can be released to 0 by the time the vehicle stops (release_decel). A state that
    starts outside that envelope (a hand-over from SUMO braking at low speed) keeps the jerk
    bound: the residual deceleration at rest is released at max_jerk while the speed stays 0.
    """
    a_cmd = min(max(cmd.accel, -vehicle.max_decel), vehicle.max_accel)
    d_cmd = min(max(cmd.steer, -vehicle.max_steer), vehicle.max_steer)
    x, y, th, v, a, st = state.x, state.y, state.theta, state.v, state.a, state.steer
    h = dt / SUBSTEPS
    da_max = vehicle.max_jerk * h  # m/s^2 per sub-step
    for _ in range(SUBSTEPS):
        x += v * math.cos(th) * h
        y += v * math.sin(th) * h
        th += v * math.tan(st) / vehicle.wheelbase * h
        v += a * h
        if v < 0.0:
            v = 0.0
        target = a + (a_cmd - a) * min(h / vehicle.accel_lag, 1.0)
        target = max(target, -release_decel(v, vehicle.max_jerk, h))  # release the brakes before rest
        a = min(max(target, a - da_max), a + da_max)  # the jerk bound comes last: it always holds
        st += (d_cmd - st) * min(h / vehicle.steer_lag, 1.0)
    v = min(v, vehicle.max_speed)
    return VehicleState(
        time=state.time + dt, x=x, y=y, theta=float(wrap_angle(th)), v=v, a=a, steer=st, jerk=(a - state.a) / dt
    )
