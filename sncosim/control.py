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
- Lateral: pure pursuit on the planned path (preview distance grows with speed); steering
  angle = atan(kappa * wheelbase), with
  a first-order lag (nuPlan: 0.05 s) and the steering limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sncosim.geometry import wrap_angle
from sncosim.types import EgoState, Trajectory, VehicleParams

SPEED_GAIN = 1.0  # 1/s: acceleration per m/s of speed error
PREVIEW_MIN_M = 4.0  # m, shortest preview distance of the lateral controller
PREVIEW_TIME_S = 0.8  # s, preview distance grows with speed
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
    best, seg, along, frac = float("inf"), 0, 0.0, 0.0
    for i in range(min(n - 1, PROJECTION_WINDOW)):
        (x0, y0), (x1, y1) = pts[i], pts[i + 1]
        dx, dy = x1 - x0, y1 - y0
        l2 = dx * dx + dy * dy
        u = 0.0 if l2 < 1e-12 else min(max(((state.x - x0) * dx + (state.y - y0) * dy) / l2, 0.0), 1.0)
        fx, fy = x0 + u * dx - state.x, y0 + u * dy - state.y
        d2 = fx * fx + fy * fy
        if d2 < best:
            best, seg, along, frac = d2, i, u * math.sqrt(l2), u
    # 2. longitudinal: wanted acceleration at the end of the step = the plan's there + feedback on
    #    the speed error here; the command inverts the actuator lag so the executed one meets it
    t_here = seg + frac  # plan index of the projection (fractional)
    v_plan = _interp(s, 3, t_here, n)
    a_want = _interp(s, 4, t_here + dt / max(plan.dt, 1e-6), n) + SPEED_GAIN * (v_plan - state.v)
    accel = state.a + (a_want - state.a) / lag_response(dt, vehicle.accel_lag)
    # 3. lateral: pure pursuit on the planned path (rear-axle reference), preview grows with speed
    remaining = max(PREVIEW_MIN_M, PREVIEW_TIME_S * state.v) + along
    tx, ty = pts[-1]
    moved = False
    for i in range(seg, n - 1):
        (x0, y0), (x1, y1) = pts[i], pts[i + 1]
        seg_len = math.hypot(x1 - x0, y1 - y0)
        if seg_len > 1e-9:
            moved = True
        if seg_len >= remaining:
            u = remaining / seg_len
            tx, ty = x0 + u * (x1 - x0), y0 + u * (y1 - y0)
            break
        remaining -= seg_len
    if not moved:  # standing plan: hold the wheel straight
        kappa = 0.0
    else:
        dx, dy = tx - state.x, ty - state.y
        dist2 = max(dx * dx + dy * dy, 1e-6)
        lat = -math.sin(state.theta) * dx + math.cos(state.theta) * dy
        kappa = 2.0 * lat / dist2
    steer = math.atan(kappa * vehicle.wheelbase)
    return Command(accel=float(accel), steer=float(steer))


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
