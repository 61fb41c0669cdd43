"""Ego motion between plans: a trajectory tracker and a kinematic bicycle with actuator lags.

The planner's trajectory is a wish; the executed motion comes from this vehicle model, so it is
physically plausible (no teleport to the planned pose). Reference point: the rear axle.
- Longitudinal: acceleration command = planned acceleration + speed-error feedback; the
  actuator follows with a first-order lag (nuPlan: 0.2 s), within the accel/decel limits.
- Lateral: pure pursuit on the planned path (preview distance grows with speed); steering
  angle = atan(kappa * wheelbase), with
  a first-order lag (nuPlan: 0.05 s) and the steering limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.geometry import interpolate_polyline, polyline_arclength, project_to_polyline, wrap_angle
from sncosim.types import EgoState, Trajectory, VehicleParams

SPEED_GAIN = 1.0  # 1/s: acceleration per m/s of speed error
PREVIEW_MIN_M = 4.0  # m, shortest preview distance of the lateral controller
PREVIEW_TIME_S = 0.8  # s, preview distance grows with speed
SUBSTEPS = 4  # integration sub-steps per control step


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
    jerk: float = 0.0  # m/s^3 over the last step

    def ego_state(self, vehicle: VehicleParams) -> EgoState:
        kappa = math.tan(self.steer) / vehicle.wheelbase
        return EgoState(self.time, self.x, self.y, self.theta, self.v, self.a, kappa, self.jerk)


@dataclass(frozen=True)
class Command:
    """What the tracker asks of the actuators."""

    accel: float  # m/s^2
    steer: float  # rad


def track(state: VehicleState, plan: Trajectory, vehicle: VehicleParams) -> Command:
    """Acceleration and steering commands that follow ``plan`` from ``state`` (pure)."""
    s = plan.states
    # where on the plan are we, and what does it want one step ahead?
    sx, _, k = project_to_polyline(np.array([[state.x, state.y]]), s[:, :2])
    seg = int(k[0])
    t_ahead = min(seg + 1, len(s) - 1)
    t_lag = min(seg + 1 + int(round(vehicle.accel_lag / max(plan.dt, 1e-6))), len(s) - 1)
    v_ref = s[t_ahead, 3]
    a_ref = s[t_lag, 4]  # look ahead by the actuator lag so the executed acceleration is on time
    accel = a_ref + SPEED_GAIN * (v_ref - state.v)
    # lateral: pure pursuit on the planned path (rear-axle reference), preview grows with speed
    preview = max(PREVIEW_MIN_M, PREVIEW_TIME_S * state.v)
    path = s[:, :2]
    arc = polyline_arclength(path)
    target_s = min(float(sx[0]) + preview, float(arc[-1]))
    if arc[-1] < 0.5:  # (nearly) standing plan: hold the wheel
        kappa = 0.0
    else:
        pt, _ = interpolate_polyline(path, arc, np.array([target_s]))
        tx, ty = pt[0]
        dx, dy = tx - state.x, ty - state.y
        dist2 = max(dx * dx + dy * dy, 1e-6)
        lat = -math.sin(state.theta) * dx + math.cos(state.theta) * dy
        kappa = 2.0 * lat / dist2
    steer = math.atan(kappa * vehicle.wheelbase)
    return Command(accel=float(accel), steer=float(steer))


def step_vehicle(state: VehicleState, cmd: Command, dt: float, vehicle: VehicleParams) -> VehicleState:
    """Advance the kinematic bicycle (rear axle) by ``dt`` seconds under ``cmd`` (pure)."""
    a_cmd = min(max(cmd.accel, -vehicle.max_decel), vehicle.max_accel)
    d_cmd = min(max(cmd.steer, -vehicle.max_steer), vehicle.max_steer)
    x, y, th, v, a, st = state.x, state.y, state.theta, state.v, state.a, state.steer
    h = dt / SUBSTEPS
    for _ in range(SUBSTEPS):
        x += v * math.cos(th) * h
        y += v * math.sin(th) * h
        th += v * math.tan(st) / vehicle.wheelbase * h
        v += a * h
        if v < 0.0:
            v = 0.0
        a += (a_cmd - a) * min(h / vehicle.accel_lag, 1.0)
        if v <= 0.0 and a < 0.0:
            a = 0.0  # at rest the brakes hold; no reversing
        st += (d_cmd - st) * min(h / vehicle.steer_lag, 1.0)
    v = min(v, vehicle.max_speed)
    return VehicleState(
        time=state.time + dt, x=x, y=y, theta=float(wrap_angle(th)), v=v, a=a, steer=st, jerk=(a - state.a) / dt
    )
