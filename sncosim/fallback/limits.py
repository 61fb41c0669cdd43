"""Limit presets of the fallback layer, every number with its source.

Curvature rate is **dκ/dt** (1/(m·s)), the time derivative of the curvature column; steering
jerk is the paper's "curvature rate × velocity" = dκ/dt · v in 1/s² (the steering part of the
yaw acceleration d(κv)/dt = κ̇v + κa, so it is bounded like a yaw acceleration in rad/s²).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

# Surrogate safety thresholds of the collision check: the paper's close-call definition (TTC < 1.5 s,
# headway < 1 s) and its close-call distance (25 cm) as the collision margin of the predicted boxes.
from sncosim.paper import CLOSE_CALL_DISTANCE_M as PAPER_CLOSE_CALL_M  # noqa: F401 (used by collision.py)
from sncosim.paper import CLOSE_CALL_HEADWAY_S as PAPER_HEADWAY_S  # noqa: F401
from sncosim.paper import CLOSE_CALL_TTC_S as PAPER_TTC_S  # noqa: F401
from sncosim.types import VehicleParams

_DEFAULT_VEHICLE = VehicleParams()

# Apollo Lincoln MKZ vehicle_param: steering-wheel rate 6.98131700798 rad/s (400 deg/s), steer
# ratio 16, wheelbase 2.8448 m -> road-wheel rate 0.436 rad/s -> dκ/dt = δ'/(L cos²δ) >= δ'/L.
APOLLO_STEER_WHEEL_RATE = 6.98131700798  # rad/s
APOLLO_STEER_RATIO = 16.0
APOLLO_WHEELBASE = 2.8448  # m
PHYSICAL_CURVATURE_RATE = APOLLO_STEER_WHEEL_RATE / APOLLO_STEER_RATIO / APOLLO_WHEELBASE  # 0.153 1/(m s)
URBAN_SPEED = 13.89  # m/s (50 km/h), speed at which the actuator's dκ/dt is taken as the steering-jerk bound
# Tyre friction: the same bound as the vehicle's emergency braking (types.VehicleParams.max_decel).
PHYSICAL_LAT_ACCEL = _DEFAULT_VEHICLE.max_decel  # m/s^2

# nuPlan comfort thresholds (nuplan-devkit ego_is_comfortable metric).
NUPLAN_MIN_LON_ACCEL = -4.05  # m/s^2
NUPLAN_MAX_LON_ACCEL = 2.40  # m/s^2
NUPLAN_MAX_LAT_ACCEL = 4.89  # m/s^2
NUPLAN_MAX_LON_JERK = 4.13  # m/s^3
NUPLAN_MAX_YAW_ACCEL = 1.93  # rad/s^2 -> comfort steering jerk (1/s^2)


@dataclass(frozen=True)
class FeasibilityLimits:
    """Bounds checked at every trajectory state (magnitudes unless signed).

    ``max_curvature_rate`` is |dκ/dt| in 1/(m·s); ``max_steering_jerk`` is |dκ/dt · v| in 1/s².
    The start tolerances say how far row 0 may be from the ego's current state.
    """

    name: str
    max_lon_jerk: float  # m/s^3
    max_accel: float  # m/s^2
    max_decel: float  # m/s^2, positive
    max_curvature: float  # 1/m
    max_curvature_rate: float  # 1/(m s), dκ/dt
    max_lat_accel: float  # m/s^2, v² κ
    max_steering_jerk: float  # 1/s², dκ/dt · v
    max_speed: float  # m/s
    start_position_tol: float = 0.5  # m: one 0.1 s step at 5 m/s (engineering choice)
    start_heading_tol: float = 0.2  # rad (engineering choice)
    start_speed_tol: float = 1.0  # m/s: 8 m/s² braking over one 0.1 s step plus slack


def physical_limits(vehicle: VehicleParams = _DEFAULT_VEHICLE) -> FeasibilityLimits:
    """What the vehicle can do: VehicleParams (accel, decel, jerk, speed, steering) + Apollo MKZ steering rate."""
    return FeasibilityLimits(
        name="physical",
        max_lon_jerk=vehicle.max_jerk,
        max_accel=vehicle.max_accel,
        max_decel=vehicle.max_decel,
        max_curvature=vehicle.max_curvature,  # tan(29.4 deg)/2.85 m = 0.197 (Apollo 0.1979)
        max_curvature_rate=PHYSICAL_CURVATURE_RATE,
        max_lat_accel=PHYSICAL_LAT_ACCEL,
        max_steering_jerk=PHYSICAL_CURVATURE_RATE * URBAN_SPEED,  # 2.13 1/s², derived, not measured
        max_speed=vehicle.max_speed,
    )


def comfort_limits(vehicle: VehicleParams = _DEFAULT_VEHICLE) -> FeasibilityLimits:
    """The paper's "more conservative" jerk / longitudinal / lateral bounds: nuPlan comfort.

    Curvature and curvature rate stay physical (the paper tightens only jerk, lon and lat accel);
    steering jerk uses nuPlan's yaw-acceleration bound.
    """
    phys = physical_limits(vehicle)
    return replace(
        phys,
        name="comfort",
        max_lon_jerk=NUPLAN_MAX_LON_JERK,
        max_accel=min(NUPLAN_MAX_LON_ACCEL, vehicle.max_accel),
        max_decel=min(-NUPLAN_MIN_LON_ACCEL, vehicle.max_decel),
        max_lat_accel=NUPLAN_MAX_LAT_ACCEL,
        max_steering_jerk=min(NUPLAN_MAX_YAW_ACCEL, phys.max_steering_jerk),
    )


PHYSICAL = physical_limits()
COMFORT = comfort_limits()


@dataclass(frozen=True)
class RssParams:
    """RSS longitudinal safe distance parameters (Shalev-Shwartz et al. 2017)."""

    response_time: float  # s, ρ
    max_accel_response: float  # m/s^2, a_acc of the rear vehicle during ρ
    min_brake_rear: float  # m/s^2, b_min the rear vehicle guarantees
    max_brake_front: float  # m/s^2, b_max the front vehicle may brake with


# What the fallback checks: the ego's own plan is known, so a_acc during ρ is the plan's
# acceleration (not the worst case, ad-rss-lib's 3.5 m/s²) and the ego brakes with its physical
# maximum (8 m/s², ad-rss-lib's b_min for the ego is 4).
PLAN_RSS = RssParams(response_time=1.0, max_accel_response=0.0, min_brake_rear=8.0, max_brake_front=8.0)
