"""The numbers taken from the paper: Vitelli et al., "SafetyNet: Safe planning for real-world
self-driving vehicles using machine-learned policies", ICRA 2022.

Each constant quotes the sentence it comes from. The metrics (:mod:`sncosim.metrics.events`,
:mod:`sncosim.metrics.rates`) and the fallback layer (:mod:`sncosim.fallback.limits`) import them
from here, so the paper's thresholds are written once.
"""

from __future__ import annotations

# Section IV-B "Metrics": the five closed-loop events.
COLLISION_DISTANCE_M = 0.05  # m: "the simulated SDV is < 5cm from the road boundaries, static obstacles, or agents"
CLOSE_CALL_DISTANCE_M = 0.25  # m: "gets within 25cm of another agent"
CLOSE_CALL_TTC_S = 1.5  # s: "has a time-to-collision < 1.5s"
CLOSE_CALL_HEADWAY_S = 1.0  # s: "or has a time headway to another agent < 1s"
DISCOMFORT_JERK = -5.0  # m/s^3: "the simulated SDV's jerk drops below -5m/s^3"
PASSIVE_SPEED_DELTA = 5.0  # m/s: "travels slower than its behavior in the dataset by < -5m/s"
OFF_ROUTE_DISTANCE_M = 10.0  # m: "deviates from the dataset route center line by > 10m"

# Section IV-B "Metrics": "All metrics are reported as the total number of events per 1000 miles."
RATE_PER_MILES = 1000.0  # miles
