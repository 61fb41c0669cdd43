"""Dynamic feasibility: every trajectory state against a FeasibilityLimits preset.

Works on a batch of trajectories ``states`` (N, T, 7) (columns of sncosim.types.STATE_COLUMNS)
at a fixed ``dt`` (s) and returns one boolean (N,) mask per failing cause. Accelerations and
curvatures come from the a / κ columns; jerk and curvature rate from their finite differences
(so a planner that leaves the jerk column at zero is still checked). Curvature rate is dκ/dt.
The step in which a braking trajectory comes to rest is not a jerk: its deceleration ends because
the vehicle stopped, not because an actuator released it, so that one difference is not checked
(a kinematic rollout that reaches v = 0 at -0.6 m/s² read as 6 m/s³, over the comfort bound 4.13:
a third of ml+fallback's fallback steps in session 21's held-out matrix failed only for it).
A trajectory with a NaN or inf fails ``non_finite`` (and every comparison with NaN is False).
"""

from __future__ import annotations

import numpy as np

from sncosim.fallback.limits import FeasibilityLimits
from sncosim.geometry import wrap_angle
from sncosim.types import KAPPA, THETA, A, EgoState, V, X, Y

EPS = 1e-6  # numerical slack on every bound
STANDSTILL_MPS = 1e-3  # m/s: at or below this a state is at rest (the jerk of arriving there is not checked)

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


def feasibility_failures_by_preset(
    states: np.ndarray, dt: float, ego: EgoState, presets: tuple[FeasibilityLimits, ...]
) -> list[dict[str, np.ndarray]]:
    """:func:`feasibility_failures` for each preset of ``presets`` (the same masks), with the derived
    quantities (jerk, curvature rate, lateral acceleration, ...) computed once for all of them."""
    s = np.asarray(states, dtype=float)
    if s.ndim == 2:
        s = s[None]
    with np.errstate(invalid="ignore", over="ignore"):
        q = _quantities(s, ego, dt)
        return [_compare(q, limits) for limits in presets]


def _failures(s: np.ndarray, dt: float, ego: EgoState, limits: FeasibilityLimits) -> dict[str, np.ndarray]:
    return _compare(_quantities(s, ego, dt), limits)


def _quantities(s: np.ndarray, ego: EgoState, dt: float) -> dict[str, np.ndarray]:
    """The per-state magnitudes the limits bound: each |.| (N, T) or (N, T-1), and the start errors (N,)."""
    v, a, k = s[..., V], s[..., A], s[..., KAPPA]
    jerk = np.diff(a, axis=1) / dt  # (N, T-1)
    # arriving at rest: braking before, at rest and not accelerating after (the brake holds the car)
    comes_to_rest = (a[:, :-1] < 0) & (v[:, 1:] <= STANDSTILL_MPS) & (np.abs(a[:, 1:]) <= EPS)
    jerk = np.where(comes_to_rest, 0.0, jerk)
    kdot = np.diff(k, axis=1) / dt  # dκ/dt, 1/(m s)
    v_mid = 0.5 * (v[:, 1:] + v[:, :-1])
    return {
        "non_finite": ~np.isfinite(s).all(axis=(1, 2)),
        "start_position": np.hypot(s[:, 0, X] - ego.x, s[:, 0, Y] - ego.y),
        "start_heading": np.abs(wrap_angle(s[:, 0, THETA] - ego.theta)),
        "start_speed": np.abs(s[:, 0, V] - ego.v),
        # row maxima ignoring NaN (fmax), as the per-state comparisons they replace (NaN compares False)
        "v_min": _lo(v), "v_max": _hi(v), "a_max": _hi(a), "a_min": _lo(a),
        "jerk": _hi(np.abs(jerk)), "k": _hi(np.abs(k)), "kdot": _hi(np.abs(kdot)), "lat": _hi(np.abs(v * v * k)),
        "steer": _hi(np.abs(kdot * v_mid)),
    }


def _hi(x: np.ndarray) -> np.ndarray:
    """Row maxima (N,) of (N, K) ignoring NaN; -inf for an all-NaN or empty row."""
    return np.fmax.reduce(x, axis=1, initial=-np.inf)


def _lo(x: np.ndarray) -> np.ndarray:
    """Row minima (N,) of (N, K) ignoring NaN; inf for an all-NaN or empty row."""
    return np.fmin.reduce(x, axis=1, initial=np.inf)


def _compare(q: dict[str, np.ndarray], limits: FeasibilityLimits) -> dict[str, np.ndarray]:
    return {
        "non_finite": q["non_finite"],
        "not_at_ego_state": (
            (q["start_position"] > limits.start_position_tol)
            | (q["start_heading"] > limits.start_heading_tol)
            | (q["start_speed"] > limits.start_speed_tol)
        ),
        "infeasible_speed": (q["v_min"] < -EPS) | (q["v_max"] > limits.max_speed + EPS),
        "infeasible_accel": (q["a_max"] > limits.max_accel + EPS) | (q["a_min"] < -limits.max_decel - EPS),
        "infeasible_jerk": q["jerk"] > limits.max_lon_jerk + EPS,
        "infeasible_curvature": q["k"] > limits.max_curvature + EPS,
        "infeasible_curvature_rate": q["kdot"] > limits.max_curvature_rate + EPS,
        "infeasible_lat_accel": q["lat"] > limits.max_lat_accel + EPS,
        "infeasible_steering_jerk": q["steer"] > limits.max_steering_jerk + EPS,
    }

