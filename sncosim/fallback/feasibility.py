"""Dynamic feasibility: every trajectory state against a FeasibilityLimits preset.

Works on a batch of trajectories ``states`` (N, T, 7) (columns of sncosim.types.STATE_COLUMNS)
at a fixed ``dt`` (s) and returns one boolean (N,) mask per failing cause. Accelerations and
curvatures come from the a / κ columns; jerk and curvature rate from their finite differences
(so a planner that leaves the jerk column at zero is still checked). Curvature rate is dκ/dt.
A trajectory with a NaN or inf fails ``non_finite`` (and every comparison with NaN is False).
"""

from __future__ import annotations

import numpy as np

from sncosim.fallback.limits import FeasibilityLimits
from sncosim.geometry import wrap_angle
from sncosim.types import KAPPA, THETA, A, EgoState, V, X, Y

EPS = 1e-6  # numerical slack on every bound

CAUSES = (
    "non_finite",  # a NaN or inf anywhere in the trajectory (a diverged model): never executable
    "not_at_ego_state",
    "infeasible_speed",
    "infeasible_accel",
    "infeasible_jerk",
    "infeasible_curvature",
    "infeasible_curvature_rate",
    "infeasible_lat_accel",
    "infeasible_steering_jerk",
)


def feasibility_failures(
    states: np.ndarray, dt: float, ego: EgoState, limits: FeasibilityLimits
) -> dict[str, np.ndarray]:
    """Boolean (N,) mask per cause in CAUSES for trajectories ``states`` (N, T, 7) or (T, 7)."""
    s = np.asarray(states, dtype=float)
    if s.ndim == 2:
        s = s[None]
    with np.errstate(invalid="ignore", over="ignore"):
        return _failures(s, dt, ego, limits)


def _failures(s: np.ndarray, dt: float, ego: EgoState, limits: FeasibilityLimits) -> dict[str, np.ndarray]:
    v, a, k = s[..., V], s[..., A], s[..., KAPPA]
    jerk = np.diff(a, axis=1) / dt  # (N, T-1)
    kdot = np.diff(k, axis=1) / dt  # dκ/dt, 1/(m s)
    v_mid = 0.5 * (v[:, 1:] + v[:, :-1])
    out = {
        "non_finite": ~np.isfinite(s).all(axis=(1, 2)),
        "not_at_ego_state": (
            (np.hypot(s[:, 0, X] - ego.x, s[:, 0, Y] - ego.y) > limits.start_position_tol)
            | (np.abs(wrap_angle(s[:, 0, THETA] - ego.theta)) > limits.start_heading_tol)
            | (np.abs(s[:, 0, V] - ego.v) > limits.start_speed_tol)
        ),
        "infeasible_speed": ((v < -EPS) | (v > limits.max_speed + EPS)).any(1),
        "infeasible_accel": ((a > limits.max_accel + EPS) | (a < -limits.max_decel - EPS)).any(1),
        "infeasible_jerk": (np.abs(jerk) > limits.max_lon_jerk + EPS).any(1),
        "infeasible_curvature": (np.abs(k) > limits.max_curvature + EPS).any(1),
        "infeasible_curvature_rate": (np.abs(kdot) > limits.max_curvature_rate + EPS).any(1),
        "infeasible_lat_accel": (np.abs(v * v * k) > limits.max_lat_accel + EPS).any(1),
        "infeasible_steering_jerk": (np.abs(kdot * v_mid) > limits.max_steering_jerk + EPS).any(1),
    }
    return out

