"""The jerk/curvature unicycle model of the paper (eqs. 2-4), in numpy.

    x' = v cos(theta), y' = v sin(theta), theta' = kappa v, v' = a, a' = j

integrated with explicit Euler at ``dt`` (s_{t+1} = s_t + s'_t dt), controls clipped by the
vehicle limits gamma (jerk, acceleration, curvature and so steering angle, speed >= 0) and, where
the limits give them, the steering actuator's rate: each curvature control may differ from the one
before by at most ``min(max_curvature_rate, max_steering_jerk / v_mid) * dt`` (v_mid the mean speed
of the two states the change lies between: the fallback's ``infeasible_curvature_rate`` and
``infeasible_steering_jerk`` checks, which a clipped plan so passes by construction).
The ML decoder (sncosim.ml) mirrors this function in torch; a test keeps them equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.types import EgoState, Trajectory, VehicleParams


@dataclass(frozen=True)
class KinematicLimits:
    """The clip set gamma of the kinematic layer (eq. 2)."""

    max_jerk: float  # m/s^3, magnitude
    max_accel: float  # m/s^2
    max_decel: float  # m/s^2, positive
    max_curvature: float  # 1/m, magnitude (tan(max steer) / wheelbase)
    max_speed: float  # m/s
    # the steering actuator: |dκ/dt| between successive controls (1/(m s)) and |dκ/dt| v (1/s²);
    # inf = not clipped (ML checkpoints written before session 33 decode without them)
    max_curvature_rate: float = math.inf
    max_steering_jerk: float = math.inf

    @property
    def clips_curvature_rate(self) -> bool:
        return math.isfinite(self.max_curvature_rate) or math.isfinite(self.max_steering_jerk)

    @staticmethod
    def from_vehicle(vehicle: VehicleParams) -> KinematicLimits:
        return KinematicLimits(
            max_jerk=vehicle.max_jerk,
            max_accel=vehicle.max_accel,
            max_decel=vehicle.max_decel,
            max_curvature=vehicle.max_curvature,
            max_speed=vehicle.max_speed,
        )


def rollout(
    start: EgoState,
    jerk: np.ndarray,
    kappa: np.ndarray,
    dt: float,
    limits: KinematicLimits,
) -> Trajectory:
    """Roll the unicycle forward from ``start`` for len(jerk) steps of ``dt`` seconds.

    ``jerk`` (T,) m/s^3 and ``kappa`` (T,) 1/m are the controls applied during each step.
    Returns T + 1 states (row 0 = start). The stored jerk/kappa columns are the *effective*
    (clipped) controls, so the trajectory is self-consistent.
    """
    jerk = np.asarray(jerk, dtype=float)
    kappa = np.asarray(kappa, dtype=float)
    n = len(jerk)
    out = np.zeros((n + 1, 7))
    x, y, th, v, a = start.x, start.y, start.theta, start.v, start.a
    out[0] = [x, y, th, v, a, np.clip(start.kappa, -limits.max_curvature, limits.max_curvature), start.jerk]
    if n == 0:
        return Trajectory(t0=start.time, dt=dt, states=out)
    kc, jc = limits.max_curvature, limits.max_jerk
    lo_a, hi_a, v_max = -limits.max_decel, limits.max_accel, limits.max_speed
    j = np.minimum(np.maximum(jerk, -jc), jc)
    # speeds and accelerations: where no clip acts (the usual plan) they are running sums, which
    # cumsum adds in the loop's order; otherwise the sequential recursion in python floats.
    # (ndarray methods, not np.* wrappers: this runs every plan)
    acc_arr = np.empty(n + 1)
    acc_arr[0] = a
    np.multiply(j, dt, out=acc_arr[1:])
    acc_arr.cumsum(out=acc_arr)
    v_arr = np.empty(n + 1)
    v_arr[0] = v
    np.multiply(acc_arr[:-1], dt, out=v_arr[1:])
    v_arr.cumsum(out=v_arr)
    a_next, v_next = acc_arr[1:], v_arr[1:]
    # (a NaN fails every comparison and takes the loop, like a clip would)
    if a_next.min() >= lo_a and a_next.max() <= hi_a and v_next.min() > 0.0 and v_next.max() < v_max:
        acc, j_eff = acc_arr, (a_next - acc_arr[:-1]) / dt
    else:
        vs, acc, j_eff = [v], [a], []
        for jt in j.tolist():
            v_n = v + a * dt
            a_n = min(max(a + jt * dt, lo_a), hi_a)
            if v_n <= 0.0:  # no reversing: come to rest and hold
                v_n, a_n = 0.0, max(a_n, 0.0)
            elif v_n >= v_max:
                v_n, a_n = v_max, min(a_n, 0.0)
            j_eff.append((a_n - a) / dt)
            v, a = v_n, a_n
            vs.append(v)
            acc.append(a)
        v_arr = np.array(vs)
    # the pose given the speeds: Euler sums as running sums (cumsum adds in order, so every value
    # is the one the step-by-step loop computes)
    k = np.minimum(np.maximum(kappa, -kc), kc)
    if limits.clips_curvature_rate and n > 1:
        k = rate_limited_curvature(k, v_arr, dt, limits)
    v_dt = v_arr[:-1]
    th = out[:, 2]
    th[1:] = k * v_dt * dt
    th.cumsum(out=th)
    out[1:, 0] = v_dt * np.cos(th[:-1]) * dt
    out[1:, 1] = v_dt * np.sin(th[:-1]) * dt
    out[:, 0].cumsum(out=out[:, 0])
    out[:, 1].cumsum(out=out[:, 1])
    out[:, 3] = v_arr
    out[:, 4] = acc
    out[:-1, 5] = k
    out[:-1, 6] = j_eff
    out[n, 5:] = out[n - 1, 5:]
    return Trajectory(t0=start.time, dt=dt, states=out)


def curvature_step_bounds(v: np.ndarray, dt: float, limits: KinematicLimits) -> np.ndarray:
    """The largest curvature change (1/m) allowed between controls t and t + 1, (len(v) - 2,):
    ``min(max_curvature_rate, max_steering_jerk / v_mid) * dt`` with v_mid the mean of the speeds
    v[t] and v[t + 1] of the two states whose kappa columns hold them (m/s)."""
    v_mid = 0.5 * (v[:-2] + v[1:-1])
    with np.errstate(divide="ignore"):
        rate = np.minimum(limits.max_curvature_rate, limits.max_steering_jerk / np.maximum(v_mid, 0.0))
    return rate * dt


def rate_limited_curvature(k: np.ndarray, v: np.ndarray, dt: float, limits: KinematicLimits) -> np.ndarray:
    """The curvature controls ``k`` (T,) 1/m with each change from the one before clipped to
    :func:`curvature_step_bounds` of the speeds ``v`` (T + 1,) m/s; control 0 is kept. Sequential (a
    clipped step moves every later one), in python floats where a clip acts."""
    bound = curvature_step_bounds(v, dt, limits)
    if np.all(np.abs(np.diff(k)) <= bound):
        return k
    out = k.tolist()
    for t, b in enumerate(bound.tolist(), start=1):
        prev = out[t - 1]
        out[t] = min(max(out[t], prev - b), prev + b)
    return np.array(out)
